"""Tiny CDR readers for the setpoint topics, so a 10 kHz storm costs microseconds per message.

``geometry_msgs/PointStamped`` and ``std_msgs/Float64``, little-endian CDR. No ROS imports.
"""

import struct
from typing import Tuple

from particle_sim.wire.markers import CDR_LE_HEADER, Buffer, CodecError

_HDR = len(CDR_LE_HEADER)
_XYZ = struct.Struct('<3d')
_F64 = struct.Struct('<d')
_U32 = struct.Struct('<I')


def _check_header(buf: Buffer, need: int) -> None:
    if len(buf) < need:
        raise CodecError(f'truncated setpoint: {len(buf)} bytes, need at least {need}')
    if bytes(buf[:_HDR]) != CDR_LE_HEADER:
        raise CodecError(f'unsupported CDR encapsulation {bytes(buf[:_HDR]).hex()}')


def parse_point_stamped(buf: Buffer) -> Tuple[str, Tuple[float, float, float]]:
    """``(frame_id, (x, y, z))`` from PointStamped CDR bytes; positions [m]."""
    _check_header(buf, _HDR + 12)
    n = _U32.unpack_from(buf, _HDR + 8)[0]
    start = _HDR + 12
    off = start + n
    off += -(off - _HDR) % 8  # the Point's doubles align to 8
    if n > len(buf) or off + _XYZ.size > len(buf):
        raise CodecError(f'truncated PointStamped: frame_id of {n} bytes in {len(buf)}')
    frame_id = bytes(buf[start:start + max(n - 1, 0)]).decode('utf-8', 'replace')
    return frame_id, _XYZ.unpack_from(buf, off)


def parse_float64(buf: Buffer) -> float:
    """The value of std_msgs/Float64 CDR bytes."""
    _check_header(buf, _HDR + 8)
    return _F64.unpack_from(buf, _HDR)[0]

