"""A numpy CDR codec for ``visualization_msgs/MarkerArray`` (ROS 2 Jazzy layout). No ROS imports.

The wire format is XCDR1 little endian, as Fast DDS writes it (the primitives are in
:mod:`particle_sim.wire.cdr`). Fast CDR leaves alignment padding unwritten,
so rclpy's padding bytes are whatever was in its buffer; this codec writes zeros there and
matches rclpy in every other byte.

:func:`encode_marker_array` and :func:`encode_segments` build the message from a handful of
pieces joined once (big arrays are copied exactly once, straight from numpy memory).
:func:`decode_marker_array` returns :class:`MarkerData` whose arrays are zero-copy views into
the buffer; every length is checked first, so a corrupt buffer raises :class:`CodecError`.
"""

import struct
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np
from numpy.typing import ArrayLike

from particle_sim.wire import cdr
from particle_sim.wire.cdr import (  # noqa: F401 - CodecError and the header: used via markers
    CDR_LE_HEADER,
    TIME,
    U32,
    Buffer,
    CodecError,
    Reader,
    Writer,
)

# Marker.type and Marker.action constants (visualization_msgs/Marker).
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
CUBE_LIST, SPHERE_LIST, POINTS, TEXT_VIEW_FACING, MESH_RESOURCE, TRIANGLE_LIST = 6, 7, 8, 9, 10, 11
ADD, MODIFY, DELETE, DELETEALL = 0, 0, 2, 3

_F64 = np.dtype('<f8')
_F32 = np.dtype('<f4')
_U8 = np.dtype('u1')

# Fixed blocks (sizes are multiples of their alignment, so one pad before each suffices).
_IDS = struct.Struct('<iii')  # id, type, action
_POSE_SCALE = struct.Struct('<10d')  # position xyz, orientation xyzw, scale xyz
_COLOR = struct.Struct('<4f')


@dataclass
class MarkerData:
    """One ``visualization_msgs/Marker`` as plain values and numpy arrays.

    ``position`` (3,) [m] and ``orientation`` (4,) xyzw float64; ``scale`` (3,) float64;
    ``color`` (4,) float32 RGBA in [0, 1]; ``points`` (K, 3) float64 [m]; ``colors`` (K, 4)
    float32; ``uv_coordinates`` (J, 2) float32; ``texture_data`` and ``mesh_data`` uint8.
    ``lifetime_sec``/``lifetime_nanosec`` of 0 means forever. Decoded arrays are read-only views.
    """

    frame_id: str = 'map'
    stamp_sec: int = 0
    stamp_nanosec: int = 0
    ns: str = ''
    id: int = 0
    type: int = 0
    action: int = ADD
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    scale: np.ndarray = field(default_factory=lambda: np.zeros(3))
    color: np.ndarray = field(default_factory=lambda: np.zeros(4, np.float32))
    lifetime_sec: int = 0
    lifetime_nanosec: int = 0
    frame_locked: bool = False
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    colors: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.float32))
    texture_resource: str = ''
    texture_stamp_sec: int = 0
    texture_stamp_nanosec: int = 0
    texture_frame_id: str = ''
    texture_format: str = ''
    texture_data: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    uv_coordinates: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    text: str = ''
    mesh_resource: str = ''
    mesh_filename: str = ''
    mesh_data: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    mesh_use_embedded_materials: bool = False


# --- encoding ---------------------------------------------------------------------------------

def _write_marker(w: Writer, m: MarkerData) -> None:
    w.put(TIME.pack(m.stamp_sec, m.stamp_nanosec), 4)
    w.string(m.frame_id)
    w.string(m.ns)
    w.put(_IDS.pack(m.id, m.type, m.action), 4)
    w.put(_POSE_SCALE.pack(*np.r_[np.ravel(m.position), np.ravel(m.orientation),
                                  np.ravel(m.scale)].tolist()), 8)
    w.put(_COLOR.pack(*np.ravel(m.color).tolist()), 4)
    w.put(TIME.pack(m.lifetime_sec, m.lifetime_nanosec), 4)
    w.put(b'\x01' if m.frame_locked else b'\x00')
    w.array(m.points, _F64, 3, 'points')
    w.array(m.colors, _F32, 4, 'colors')
    w.string(m.texture_resource)
    w.put(TIME.pack(m.texture_stamp_sec, m.texture_stamp_nanosec), 4)
    w.string(m.texture_frame_id)
    w.string(m.texture_format)
    w.array(m.texture_data, _U8, 0, 'texture_data')
    w.array(m.uv_coordinates, _F32, 2, 'uv_coordinates')
    w.string(m.text)
    w.string(m.mesh_resource)
    w.string(m.mesh_filename)
    w.array(m.mesh_data, _U8, 0, 'mesh_data')
    w.put(b'\x01' if m.mesh_use_embedded_materials else b'\x00')


def encode_marker_array(markers: Sequence[MarkerData]) -> bytes:
    """Serialize a sequence of :class:`MarkerData` as one ``MarkerArray`` CDR message (bytes)."""
    w = Writer()
    w.put(U32.pack(len(markers)), 4)
    for m in markers:
        _write_marker(w, m)
    return w.join()


def encode_segments(segments: ArrayLike, colors: ArrayLike, frame_id: str = 'map',
                    stamp: Tuple[int, int] = (0, 0), ns: str = 'segments',
                    line_width: float = 0.02, marker_id: int = 0,
                    max_segments_per_marker: Optional[int] = None) -> bytes:
    """The ``particles/segments`` message: LINE_LIST marker(s) straight from numpy.

    ``segments`` (N, 2, 3) float64 [m] (tail, head per particle), ``colors`` (N, 2, 4) float32
    RGBA, ``stamp`` (sec, nanosec), ``line_width`` [m] goes to ``scale.x``. With
    ``max_segments_per_marker`` the particles are split over markers with ids ``marker_id``,
    ``marker_id + 1``, ... in particle order. Returns the CDR bytes.
    """
    segments = np.asarray(segments)
    colors = np.asarray(colors)
    n = segments.shape[0]
    if segments.shape != (n, 2, 3) or colors.shape != (n, 2, 4):
        raise ValueError(f'need segments (N, 2, 3) and colors (N, 2, 4), got '
                         f'{segments.shape} and {colors.shape}')
    pts = np.ascontiguousarray(segments, dtype=_F64).reshape(2 * n, 3)
    cols = np.ascontiguousarray(colors, dtype=_F32).reshape(2 * n, 4)
    chunk = n if not max_segments_per_marker else int(max_segments_per_marker)
    bounds = [(0, n)] if n <= chunk else [(a, min(a + chunk, n)) for a in range(0, n, chunk)]
    sec, nanosec = stamp
    head = TIME.pack(sec, nanosec)
    tail = (_POSE_SCALE.pack(0, 0, 0, 0, 0, 0, 1, line_width, 0, 0)
            + _COLOR.pack(1, 1, 1, 1) + TIME.pack(0, 0) + b'\x00')
    w = Writer()
    w.put(U32.pack(len(bounds)), 4)
    for k, (a, b) in enumerate(bounds):
        w.put(head, 4)
        w.string(frame_id)
        w.string(ns)
        w.put(_IDS.pack(marker_id + k, LINE_LIST, ADD), 4)
        w.put(tail, 8)
        w.array(pts[2 * a:2 * b], _F64, 3, 'points')
        w.array(cols[2 * a:2 * b], _F32, 4, 'colors')
        # Empty texture_resource, texture, uv_coordinates, text, mesh_resource, mesh_file.
        w.put(_EMPTY_TAIL_A, 4)
        w.put(_EMPTY_TAIL_B, 4)
    return w.join()


# texture_resource '', texture (stamp 0, frame_id '', format '', data []) ...
_EMPTY_TAIL_A = (U32.pack(1) + b'\x00\x00\x00\x00' + TIME.pack(0, 0) + U32.pack(1)
                 + b'\x00\x00\x00\x00' + U32.pack(1) + b'\x00\x00\x00\x00' + U32.pack(0))
# ... uv_coordinates [], text '', mesh_resource '', mesh_file ('', []), use_embedded false.
_EMPTY_TAIL_B = (U32.pack(0) + U32.pack(1) + b'\x00\x00\x00\x00' + U32.pack(1)
                 + b'\x00\x00\x00\x00' + U32.pack(1) + b'\x00\x00\x00\x00' + U32.pack(0)
                 + b'\x00')


# --- decoding ---------------------------------------------------------------------------------

def _read_marker(r: Reader) -> MarkerData:
    sec, nsec = r.unpack(TIME, 4, 'header.stamp')
    frame_id = r.string('header.frame_id')
    ns = r.string('ns')
    mid, mtype, action = r.unpack(_IDS, 4, 'id/type/action')
    r.align(8)
    ps = np.frombuffer(r.buf, _F64, 10, r.take(80, 'pose/scale'))
    r.align(4)
    color = np.frombuffer(r.buf, _F32, 4, r.take(16, 'color'))
    lsec, lnsec = r.unpack(TIME, 4, 'lifetime')
    frame_locked = r.boolean('frame_locked')
    points = r.array(_F64, 3, 'points')
    colors = r.array(_F32, 4, 'colors')
    texture_resource = r.string('texture_resource')
    tsec, tnsec = r.unpack(TIME, 4, 'texture.header.stamp')
    tframe = r.string('texture.header.frame_id')
    tformat = r.string('texture.format')
    tdata = r.array(_U8, 0, 'texture.data')
    uv = r.array(_F32, 2, 'uv_coordinates')
    text = r.string('text')
    mesh_resource = r.string('mesh_resource')
    mesh_filename = r.string('mesh_file.filename')
    mesh_data = r.array(_U8, 0, 'mesh_file.data')
    embedded = r.boolean('mesh_use_embedded_materials')
    return MarkerData(
        frame_id, sec, nsec, ns, mid, mtype, action, ps[0:3], ps[3:7], ps[7:10], color,
        lsec, lnsec, frame_locked, points, colors, texture_resource, tsec, tnsec, tframe,
        tformat, tdata, uv, text, mesh_resource, mesh_filename, mesh_data, embedded)


def _reader(buf: Buffer, pads: Optional[List[int]] = None) -> Reader:
    return cdr.reader(buf, 'MarkerArray', pads)


def decode_marker_array(buf: Buffer) -> List[MarkerData]:
    """Parse CDR bytes of a ``MarkerArray`` into a list of :class:`MarkerData` (array views).

    Raises :class:`CodecError` for a truncated or corrupt buffer; never reads past its end.
    """
    r = _reader(buf)
    count = r.u32('markers count')
    # The smallest marker is well over 100 bytes: reject absurd counts before looping.
    if count * 100 > r.end:
        raise CodecError(f'corrupt MarkerArray: {count} markers cannot fit in {r.end} bytes')
    markers = [_read_marker(r) for _ in range(count)]
    if r.end - r.off > 8:
        raise CodecError(f'corrupt MarkerArray: {r.end - r.off} bytes left after the markers')
    return markers


def padding_offsets(buf: Buffer) -> List[int]:
    """Offsets of the alignment padding bytes in ``buf`` (those Fast CDR leaves unwritten)."""
    pads: List[int] = []
    r = _reader(buf, pads)
    for _ in range(r.u32('markers count')):
        _read_marker(r)
    pads.extend(range(r.off, r.end))  # trailing pad to a multiple of 4 (rclpy may add it)
    return pads
