"""XCDR1 little-endian primitives shared by the package's codecs: a writer and a bounded reader.

No ROS imports. The wire format is what Fast DDS writes: a 4-byte encapsulation header
``00 01 00 00``, then every primitive aligned to its size (at most 8) counted from the end of
that header; strings are ``uint32 length`` (including the NUL), the bytes and the NUL;
sequences are ``uint32 count`` then the elements. Padding is written as zeros.
"""

import struct
from typing import Any, List, Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

# What a decoder reads: anything with the buffer protocol (bytes, bytearray, memoryview, a
# uint8 numpy array). Loose on purpose: typeshed gives numpy arrays the protocol only from 3.12.
Buffer = Any

CDR_LE_HEADER = b'\x00\x01\x00\x00'
HEADER_SIZE = len(CDR_LE_HEADER)
U32 = struct.Struct('<I')
TIME = struct.Struct('<iI')  # sec, nanosec (builtin_interfaces Time and Duration)


class CodecError(ValueError):
    """The buffer is not a message this codec can read (corrupt, truncated, big endian)."""


class Writer:
    """Collects byte pieces; ``pos`` counts from the end of the encapsulation header."""

    __slots__ = ('parts', 'pos')

    def __init__(self) -> None:
        self.parts: List[Union[bytes, memoryview]] = [CDR_LE_HEADER]
        self.pos = 0

    def put(self, b: Union[bytes, memoryview], align: int = 1) -> None:
        pad = -self.pos % align
        if pad:
            self.parts.append(b'\x00' * pad)
        self.parts.append(b)
        self.pos += pad + len(b)

    def string(self, s: str) -> None:
        b = s.encode('utf-8')
        self.put(U32.pack(len(b) + 1), 4)
        self.put(b + b'\x00')

    def array(self, a: ArrayLike, dtype: np.dtype, width: int, what: str) -> None:
        """A sequence: count (rows) then the rows' raw bytes, copied once at join time."""
        a = np.asarray(a)
        if a.size == 0:
            self.put(U32.pack(0), 4)
            return
        a = np.ascontiguousarray(a, dtype=dtype)
        if width and (a.ndim != 2 or a.shape[1] != width):
            raise ValueError(f'{what} must have shape (K, {width}), got {a.shape}')
        self.put(U32.pack(a.shape[0] if width else a.size), 4)
        self.put(a.data.cast('B'), dtype.itemsize)

    def join(self) -> bytes:
        return b''.join(self.parts)


class Reader:
    """Bounds-checked cursor over a CDR message; ``off`` is an absolute offset into ``buf``.

    ``kind`` names the message type in errors. Construct it with :func:`reader`.
    """

    __slots__ = ('buf', 'mv', 'off', 'end', 'pads', 'kind')

    def __init__(self, buf: Buffer, kind: str, pads: Optional[List[int]] = None) -> None:
        self.buf = buf
        self.kind = kind
        self.mv = memoryview(buf).cast('B')
        self.end = len(self.mv)
        self.off = HEADER_SIZE
        self.pads = pads  # when a list, collects the offsets of padding bytes (for tests)

    def align(self, n: int) -> None:
        pad = -(self.off - HEADER_SIZE) % n
        if pad:
            if self.pads is not None:
                self.pads.extend(range(self.off, min(self.off + pad, self.end)))
            self.off += pad

    def take(self, nbytes: int, what: str) -> int:
        if nbytes < 0 or self.off + nbytes > self.end:
            raise CodecError(f'truncated {self.kind}: {what} needs {nbytes} bytes at offset '
                             f'{self.off}, buffer has {self.end}')
        o = self.off
        self.off = o + nbytes
        return o

    def unpack(self, st: struct.Struct, align: int, what: str) -> Tuple:
        self.align(align)
        return st.unpack_from(self.mv, self.take(st.size, what))

    def u32(self, what: str) -> int:
        return self.unpack(U32, 4, what)[0]

    def string(self, what: str) -> str:
        n = self.u32(what + ' length')
        o = self.take(n, what)
        if n == 0:
            return ''
        if self.mv[o + n - 1] != 0:
            raise CodecError(f'corrupt {self.kind}: {what} at offset {o} is not NUL-terminated')
        try:
            return bytes(self.mv[o:o + n - 1]).decode('utf-8')
        except UnicodeDecodeError as e:
            raise CodecError(f'corrupt {self.kind}: {what} is not UTF-8 ({e})') from None

    def array(self, dtype: np.dtype, width: int, what: str) -> np.ndarray:
        count = self.u32(what + ' count')
        per = dtype.itemsize * max(width, 1)
        if count == 0:
            shape = (0, width) if width else (0,)
            return np.zeros(shape, dtype)
        self.align(dtype.itemsize)
        if count * per > self.end - self.off:
            raise CodecError(f'truncated {self.kind}: {what} claims {count} elements at offset '
                             f'{self.off}, only {self.end - self.off} bytes left')
        o = self.take(count * per, what)
        a = np.frombuffer(self.buf, dtype, count * max(width, 1), o)
        return a.reshape(count, width) if width else a

    def boolean(self, what: str) -> bool:
        v = self.mv[self.take(1, what)]
        if v > 1:
            raise CodecError(f'corrupt {self.kind}: {what} is {v}, not a bool')
        return bool(v)


def reader(buf: Buffer, kind: str, pads: Optional[List[int]] = None) -> Reader:
    """A :class:`Reader` over ``buf`` after checking the little-endian encapsulation header."""
    try:
        r = Reader(buf, kind, pads)
    except TypeError as e:
        raise CodecError(f'not a byte buffer: {e}') from None
    if r.end < HEADER_SIZE + 4:
        raise CodecError(f'truncated {kind}: {r.end} bytes is shorter than the header')
    head = bytes(r.mv[:HEADER_SIZE])
    if head != CDR_LE_HEADER:
        raise CodecError(f'unsupported CDR encapsulation {head.hex()} (need little-endian '
                         f'{CDR_LE_HEADER.hex()})')
    return r
