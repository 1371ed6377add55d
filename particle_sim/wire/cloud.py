"""``particles/cloud``: a ``sensor_msgs/PointCloud2`` codec and its reusable frame. No ROS.

One point per particle, 22 bytes, little endian (``FIELDS``; docs/simulator.md has the table):

====== ====== ======== ===================================================================
name   offset datatype meaning
====== ====== ======== ===================================================================
x      0      FLOAT32  position after the step [m], frame ``map``
y      4      FLOAT32
z      8      FLOAT32
rgb    12     UINT32   head colour ``0xFFRRGGBB`` (bytes B, G, R, 0xFF): RViz's RGB8 and
                       Foxglove's "BGR (packed)" colour by it without settings
dx_mm  16     INT16    the step's displacement, head - start, in mm (see core/quantize.py:
dy_mm  18     INT16    start = head - 0.001 * d is within 0.5 mm per axis; beyond 32.767 m
dz_mm  20     INT16    the vector is scaled down to fit)
====== ====== ======== ===================================================================

``height`` 1, ``width`` N, ``point_step`` 22, ``row_step`` 22 N, ``is_bigendian`` false,
``is_dense`` true. :class:`CloudFrame` lays the message out once and keeps numpy views onto
its fields, so each step writes the points in place (as :mod:`~particle_sim.wire.segment_frame`
does for the segments). :func:`decode_cloud` reads any PointCloud2 (views, bounds checked) and
:func:`field` gives one field of it as a strided numpy view over the field table.
"""

import struct
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from particle_sim.wire import cdr
from particle_sim.wire.cdr import TIME, U32, Buffer, CodecError, Writer

# sensor_msgs/PointField datatypes
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)
DTYPES = {INT8: 'i1', UINT8: 'u1', INT16: 'i2', UINT16: 'u2', INT32: 'i4', UINT32: 'u4',
          FLOAT32: 'f4', FLOAT64: 'f8'}

Field = Tuple[str, int, int, int]  # name, offset, datatype, count
FIELDS: Tuple[Field, ...] = (
    ('x', 0, FLOAT32, 1), ('y', 4, FLOAT32, 1), ('z', 8, FLOAT32, 1),
    ('rgb', 12, UINT32, 1),
    ('dx_mm', 16, INT16, 1), ('dy_mm', 18, INT16, 1), ('dz_mm', 20, INT16, 1),
)
POINT_STEP = 22  # [bytes]
_ALIGN = 8
_FIELD_TAIL = struct.Struct('<I')


def encode_cloud(data: np.ndarray, n: int, frame_id: str = 'map',
                 stamp: Tuple[int, int] = (0, 0), fields: Sequence[Field] = FIELDS,
                 point_step: int = POINT_STEP, is_dense: bool = True) -> bytes:
    """The CDR bytes of a PointCloud2 of ``n`` points (height 1) whose ``data`` (uint8,
    ``n * point_step`` bytes) is already laid out by ``fields``."""
    data = np.ascontiguousarray(data, np.uint8).reshape(-1)
    if data.size != n * point_step:
        raise ValueError(f'data has {data.size} bytes, {n} points of {point_step} need '
                         f'{n * point_step}')
    w = Writer()
    w.put(TIME.pack(*stamp), 4)
    w.string(frame_id)
    w.put(struct.pack('<II', 1, n), 4)  # height, width
    w.put(U32.pack(len(fields)), 4)
    for name, offset, datatype, count in fields:
        w.string(name)
        w.put(U32.pack(offset), 4)
        w.put(bytes([datatype]))
        w.put(_FIELD_TAIL.pack(count), 4)
    w.put(b'\x00')  # is_bigendian
    w.put(struct.pack('<II', point_step, point_step * n), 4)
    w.put(U32.pack(data.size), 4)
    w.put(data.data.cast('B'))
    w.put(b'\x01' if is_dense else b'\x00')
    return w.join()


class CloudFrame:
    """A reusable ``particles/cloud`` message for ``n`` particles (:func:`encode_cloud` layout).

    ``head`` (n, 3) float32 [m], ``rgb`` (n,) uint32 and ``disp`` (n, 3) int16 [mm] are
    writable views into ``buffer`` (uint8, the whole CDR message). ``key`` is what the layout
    depends on.
    """

    def __init__(self, n: int, frame_id: str = 'map') -> None:
        self.key = _key(n, frame_id)
        template = encode_cloud(np.zeros(n * POINT_STEP, np.uint8), n, frame_id)
        raw = np.empty(len(template) + _ALIGN, np.uint8)
        start = -raw.ctypes.data % _ALIGN
        self.buffer = raw[start:start + len(template)]
        self.buffer[:] = np.frombuffer(template, np.uint8)
        self.data_offset = len(template) - 1 - n * POINT_STEP  # is_dense is the last byte
        data = self.buffer[self.data_offset:self.data_offset + n * POINT_STEP]
        self.head = _view(data, n, 0, np.float32, 3)
        self.rgb = _view(data, n, 12, np.uint32, 0)
        self.disp = _view(data, n, 16, np.int16, 3)

    def set_stamp(self, sec: int, nanosec: int) -> None:
        """Write ``header.stamp`` (sec, nanosec since the epoch)."""
        TIME.pack_into(self.buffer.data, cdr.HEADER_SIZE, sec, nanosec)


def _view(data: np.ndarray, n: int, offset: int, dtype: type, width: int) -> np.ndarray:
    dt = np.dtype(dtype)
    if n == 0:
        return np.zeros((0, width) if width else (0,), dt)
    if width:
        return np.ndarray((n, width), dt, data, offset, (POINT_STEP, dt.itemsize))
    return np.ndarray((n,), dt, data, offset, (POINT_STEP,))


Key = Tuple[int, str]


def _key(n: int, frame_id: str) -> Key:
    return int(n), frame_id


def reuse(frame: Optional[CloudFrame], n: int, frame_id: str = 'map') -> CloudFrame:
    """``frame`` if its layout still fits, else a new :class:`CloudFrame` (None: new)."""
    if frame is not None and frame.key == _key(n, frame_id):
        return frame
    return CloudFrame(n, frame_id)


@dataclass
class CloudData:
    """A decoded PointCloud2: header, field table (name -> (offset, datatype, count)) and
    ``data`` (uint8 view into the buffer)."""

    frame_id: str
    stamp_sec: int
    stamp_nanosec: int
    height: int
    width: int
    fields: Dict[str, Tuple[int, int, int]]
    field_order: List[str]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: np.ndarray
    is_dense: bool

    @property
    def count(self) -> int:
        return self.height * self.width


def decode_cloud(buf: Buffer, pads: Optional[List[int]] = None) -> CloudData:
    """Parse CDR bytes of a ``PointCloud2``; :class:`~particle_sim.wire.cdr.CodecError` for a
    truncated or inconsistent message (sizes, field offsets). ``data`` is a zero-copy view.
    ``pads``, a list, collects the offsets of the alignment padding bytes (for tests)."""
    r = cdr.reader(buf, 'PointCloud2', pads)
    sec, nsec = r.unpack(TIME, 4, 'header.stamp')
    frame_id = r.string('header.frame_id')
    height, width = r.unpack(struct.Struct('<II'), 4, 'height/width')
    nfields = r.u32('fields count')
    if nfields * 13 > r.end:
        raise CodecError(f'corrupt PointCloud2: {nfields} fields cannot fit in {r.end} bytes')
    fields: Dict[str, Tuple[int, int, int]] = {}
    order: List[str] = []
    for k in range(nfields):
        name = r.string(f'fields[{k}].name')
        (offset,) = r.unpack(U32, 4, f'fields[{k}].offset')
        datatype = r.mv[r.take(1, f'fields[{k}].datatype')]
        (count,) = r.unpack(U32, 4, f'fields[{k}].count')
        fields[name] = (offset, datatype, count)
        order.append(name)
    big = r.boolean('is_bigendian')
    point_step, row_step = r.unpack(struct.Struct('<II'), 4, 'point_step/row_step')
    data = r.array(np.dtype('u1'), 0, 'data')
    dense = r.boolean('is_dense')
    c = CloudData(frame_id, sec, nsec, height, width, fields, order, big, point_step, row_step,
                  data, dense)
    _check(c)
    return c


def _check(c: CloudData) -> None:
    if c.height and c.width and (c.row_step < c.point_step * c.width
                                 or c.data.size != c.row_step * c.height):
        raise CodecError(f'inconsistent PointCloud2: {c.data.size} bytes of data for height '
                         f'{c.height}, width {c.width}, point_step {c.point_step}, row_step '
                         f'{c.row_step}')
    for name, (offset, datatype, count) in c.fields.items():
        if datatype not in DTYPES:
            raise CodecError(f'PointCloud2 field {name!r} has unknown datatype {datatype}')
        size = np.dtype(DTYPES[datatype]).itemsize * max(count, 1)
        if offset + size > c.point_step:
            raise CodecError(f'PointCloud2 field {name!r} ({size} bytes at offset {offset}) '
                             f'does not fit in point_step {c.point_step}')


def field(c: CloudData, name: str, as_uint32: bool = False) -> Optional[np.ndarray]:
    """Field ``name`` of every point, (count,) or (count, field count), as a strided view over
    the data (rows of ``row_step``); None when the cloud has no such field. ``as_uint32``
    reads a 4-byte field's bits as uint32 (a packed colour declared FLOAT32 or INT32), and
    gives None for a field of another size."""
    if name not in c.fields:
        return None
    offset, datatype, count = c.fields[name]
    dt = np.dtype(DTYPES[datatype])
    if as_uint32:
        if dt.itemsize != 4:
            return None
        dt = np.dtype('u4')
    dt = dt.newbyteorder('>' if c.is_bigendian else '<')
    shape: Tuple[int, ...] = (c.height, c.width) + ((count,) if count > 1 else ())
    strides: Tuple[int, ...] = (c.row_step, c.point_step) + ((dt.itemsize,) if count > 1 else ())
    if c.count == 0:
        return np.zeros((0,) + shape[2:], dt)
    v = np.ndarray(shape, dt, c.data, offset, strides)
    return v.reshape((c.count,) + shape[2:])
