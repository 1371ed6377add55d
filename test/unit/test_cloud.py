"""particles/cloud: the field table the docs promise, the bytes rclpy reads, an independent
decode back to the physics state, and the quantized displacement's error bound."""

import os
import re

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from conftest import REPO
from particle_sim.core import colors, quantize
from particle_sim.core.backend import numba_available
from particle_sim.core.sim_params import SimParams
from particle_sim.core.system import ParticleSystem
from particle_sim.simulation.outputs import CloudOutput, SegmentsOutput
from particle_sim.wire import cloud
from particle_sim.wire.cdr import CodecError
from particle_sim.wire.markers import encode_segments
from particle_sim.wire.segment_frame import SegmentFrame

DATATYPES = {'INT8': 1, 'UINT8': 2, 'INT16': 3, 'UINT16': 4, 'INT32': 5, 'UINT32': 6,
             'FLOAT32': 7, 'FLOAT64': 8}
NUMPY_OF = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}


def documented_table():
    """The field table of docs/simulator.md, and the sentence with the other fields."""
    text = open(os.path.join(REPO, 'docs', 'simulator.md')).read()
    section = text.split('### The `particles/cloud` field table', 1)[1]
    rows = []
    for line in section.splitlines()[1:]:
        if not line.startswith('|'):
            if rows:
                break
            continue
        cells = [c.strip() for c in line.strip('|').split('|')]
        if cells[0] in ('name',) or set(cells[0]) <= {'-'}:
            continue
        name, offset, datatype, count = cells[:4]
        rows.append((name.strip('`'), int(offset), DATATYPES[datatype.split()[0]], int(count)))
    rest = section[section.index(rows and '`height`'):].split('\n\n', 1)[0]
    return rows, rest


def test_the_field_table_is_what_the_docs_say():
    rows, rest = documented_table()
    assert tuple(rows) == cloud.FIELDS
    assert '`point_step` 22' in rest and cloud.POINT_STEP == 22
    assert '`row_step` 22·N' in rest and '`is_dense` true' in rest and '`height` 1' in rest
    assert '`is_bigendian` false' in rest
    # ... and what a real message carries, read by rclpy.
    f = cloud.CloudFrame(7, 'map')
    msg = deserialize_message(f.buffer.tobytes(), PointCloud2)
    assert [(x.name, x.offset, x.datatype, x.count) for x in msg.fields] == rows
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 7, 22, 154)
    assert msg.is_dense and not msg.is_bigendian and msg.header.frame_id == 'map'
    assert PointField.FLOAT32 == 7 and PointField.UINT32 == 6 and PointField.INT16 == 3
    assert cloud.POINT_STEP <= 24


@pytest.mark.parametrize('frame_id', ['', 'm', 'map', 'odom_', 'world_abcd'])
@pytest.mark.parametrize('n', [0, 1, 3, 1000])
def test_frame_bytes_are_what_rclpy_serializes(n, frame_id):
    f = cloud.CloudFrame(n, frame_id)
    rng = np.random.default_rng(n)
    f.head[:] = rng.normal(size=(n, 3))
    f.disp[:] = rng.integers(-30000, 30000, (n, 3))
    f.rgb[:] = rng.integers(0, 2**32, n, dtype=np.uint32)
    f.set_stamp(1234, 567890)
    mine = f.buffer.tobytes()
    msg = deserialize_message(mine, PointCloud2)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567890)
    theirs = serialize_message(msg)
    pads = []
    cloud.decode_cloud(mine, pads)
    assert len(theirs) == len(mine)
    differ = [i for i in range(len(mine)) if mine[i] != theirs[i]]
    assert set(differ) <= set(pads), 'only the padding rclpy leaves unwritten may differ'
    assert mine == cloud.encode_cloud(f.buffer[f.data_offset:f.data_offset + 22 * n], n,
                                      frame_id, (1234, 567890))


def rviz_decode(msg):
    """The cloud's points as RViz reads them: numpy over the message's own field table."""
    dtype = np.dtype({'names': [f.name for f in msg.fields],
                      'formats': ['<' + NUMPY_OF[f.datatype] for f in msg.fields],
                      'offsets': [f.offset for f in msg.fields], 'itemsize': msg.point_step})
    return np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype, msg.width)


@pytest.mark.parametrize('backend', ['numpy', 'numba'])
@pytest.mark.parametrize('mode', colors.COLOR_MODES)
def test_an_independent_decode_gives_the_physics_state(backend, mode):
    if backend == 'numba' and not numba_available():
        pytest.skip('numba is not installed')
    ps = ParticleSystem(5000, SimParams(obstacle_centers=[[0, 0, 1]], obstacle_radii=[0.5]),
                        seed=4, backend=backend)
    for _ in range(40):
        ps.step()
    out = CloudOutput(None, lambda: 1)
    f = cloud.CloudFrame(ps.count)
    rows = colors.color_rows(mode, age=ps.age, life=ps.life, v=ps.v, m=ps.m)
    out.fill(f, ps, rows, (7, 8))
    msg = deserialize_message(f.buffer.tobytes(), PointCloud2)
    pts = rviz_decode(msg)
    head = np.column_stack([pts['x'], pts['y'], pts['z']])
    np.testing.assert_array_equal(head, ps.x.astype(np.float32))  # within float32 of the state
    assert np.abs(head - ps.x).max() <= 4e-7 * max(1.0, np.abs(ps.x).max())
    start = head - 1e-3 * np.column_stack([pts['dx_mm'], pts['dy_mm'], pts['dz_mm']])
    err = np.abs(start - ps.segments[:, 0])
    assert err.max() <= 0.5e-3 + 1e-5, f'segment start off by {err.max() * 1e3:.3f} mm'
    assert err.max() > 1e-4, 'the displacement is really quantized, not exact'
    moving = np.abs(ps.segments[:, 1] - ps.segments[:, 0]).max(axis=1) > 0.01
    assert moving.mean() > 0.5  # the test state has real motion blur to carry
    rgb = pts['rgb']
    assert (rgb >> 24 == 0xFF).all()
    want = colors.PACKED_UNIFORM if rows is None else colors.PACKED_LUT[rows]
    np.testing.assert_array_equal(rgb, want)
    seg_head = colors.colors_from_rows(rows, ps.count)[:, 1, :3]  # what the segments carry
    bgr = np.column_stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255]) / 255.0
    assert np.abs(bgr - seg_head).max() <= 0.5 / 255 + 1e-6


def test_numba_and_numpy_encode_the_same_bytes_including_overflow():
    if not numba_available():
        pytest.skip('numba is not installed')
    rng = np.random.default_rng(3)
    n = 20_000
    seg = np.empty((n, 2, 3))
    seg[:, 1] = rng.uniform(-25, 25, (n, 3))
    seg[:, 0] = seg[:, 1] - rng.normal(0, 0.3, (n, 3))
    seg[:50, 0] = seg[:50, 1] - rng.uniform(-80, 80, (50, 3))  # beyond 32.767 m: scaled
    rows = rng.integers(0, 256, n).astype(np.intp)
    out = []
    for use_numba in (False, True):
        f = cloud.CloudFrame(n)
        clamped = quantize.encode_points(seg, f.head, f.disp, f.rgb, rows, colors.PACKED_LUT,
                                         colors.PACKED_UNIFORM, use_numba)
        out.append((f.buffer.tobytes(), clamped))
    assert out[0] == out[1]
    assert 0 < out[0][1] <= 50


def test_quantized_starts_are_within_half_a_millimetre_and_overflow_keeps_direction():
    rng = np.random.default_rng(11)
    seg = np.empty((100_000, 2, 3))
    seg[:, 1] = rng.uniform(-25, 25, (100_000, 3))
    seg[:, 0] = seg[:, 1] - rng.normal(0, 0.5, (100_000, 3))
    head, disp, clamped = quantize.quantize(seg)
    assert clamped == 0
    err = np.abs(quantize.starts(head, disp) - seg[:, 0])
    assert err.max() <= 0.5e-3 + 4e-6  # rounding, plus float32 evaluation at 25 m
    assert np.linalg.norm(quantize.starts(head, disp) - seg[:, 0], axis=1).max() <= 0.87e-3
    far = np.array([[[-40.0, 3.0, 0.0], [0.0, 0.0, 0.0]]])  # a 40 m step
    head, disp, clamped = quantize.quantize(far)
    assert clamped == 1 and disp[0].tolist() == [32767, -2458, 0]
    respawned = np.repeat([[[-3.0, 0.0, 0.3]]], 2, axis=1)  # both ends at the emitter
    assert quantize.quantize(respawned)[1].tolist() == [[0, 0, 0]]


def test_the_segments_frame_of_a_step_is_byte_identical_to_the_old_encoder():
    ps = ParticleSystem(3000, SimParams(), seed=2, backend='numpy')
    for _ in range(10):
        ps.step()
    f = SegmentFrame(ps.count)
    f.points[:] = ps.segments
    rows = colors.color_rows('age', age=ps.age, life=ps.life)
    SegmentsOutput(None, lambda: 1).fill(f, ps, rows, (5, 6))
    old = encode_segments(ps.segments, colors.segment_colors('age', ps.count, age=ps.age,
                                                             life=ps.life), 'map', (5, 6))
    assert f.buffer.tobytes() == old


@pytest.mark.parametrize('cut', [0, 4, 7, 30, 60, 150, -25, -1])
def test_a_truncated_or_garbled_cloud_is_a_codec_error(cut):
    f = cloud.CloudFrame(5)
    good = f.buffer.tobytes()
    with pytest.raises(CodecError):
        cloud.decode_cloud(good[:cut] if cut else b'')
    bad = bytearray(good)
    bad[-1] = 7  # is_dense is not a bool
    with pytest.raises(CodecError):
        cloud.decode_cloud(bytes(bad))


def test_inconsistent_sizes_and_fields_are_refused():
    good = bytearray(cloud.encode_cloud(np.zeros(3 * 22, np.uint8), 3, 'map'))
    assert cloud.decode_cloud(bytes(good)).width == 3
    good[24:28] = (4).to_bytes(4, 'little')  # width 4 (after stamp, frame_id 'map', height)
    with pytest.raises(CodecError, match='inconsistent'):
        cloud.decode_cloud(bytes(good))
    with pytest.raises(CodecError, match='does not fit'):
        cloud.decode_cloud(cloud.encode_cloud(
            np.zeros(4 * 8, np.uint8), 4, fields=(('x', 6, 7, 1),), point_step=8))
    rng = np.random.default_rng(0)
    for _ in range(300):  # random garbage never reads out of bounds
        buf = bytes(rng.integers(0, 256, rng.integers(0, 400), dtype=np.uint8))
        try:
            c = cloud.decode_cloud(b'\x00\x01\x00\x00' + buf)
        except CodecError:
            continue
        for name in c.fields:
            cloud.field(c, name)


def test_documented_names_are_the_code_names():
    text = open(os.path.join(REPO, 'docs', 'simulator.md')).read()
    for name, *_ in cloud.FIELDS:
        assert re.search(rf'`{name}`', text), name
