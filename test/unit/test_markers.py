"""The numpy MarkerArray codec against rclpy's own serializer, byte by byte."""

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, PointStamped
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import ColorRGBA, Float64
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from particle_sim.core import colors as pc
from particle_sim.core.backend import numba_available
from particle_sim.wire import markers as mk
from particle_sim.wire.setpoints import parse_float64, parse_point_stamped

LETTERS = 'abcdefghi'


def ros_line_list(seg, col, frame_id, ns, stamp=(7, 123), width=0.02, marker_id=0):
    """The rclpy Marker that encode_segments must reproduce."""
    m = Marker(ns=ns, id=marker_id, type=Marker.LINE_LIST, action=Marker.ADD)
    m.header.frame_id = frame_id
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.pose.orientation.w = 1.0
    m.scale.x = width
    m.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    m.points = [Point(x=x, y=y, z=z) for x, y, z in seg.reshape(-1, 3).tolist()]
    m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in col.reshape(-1, 4).tolist()]
    return m


def assert_same_bytes(ours, ref):
    """Equal length, equal in every byte Fast CDR writes; our padding is zero."""
    assert len(ours) == len(ref)
    pads = mk.padding_offsets(ref)
    assert pads == mk.padding_offsets(ours)
    a = np.frombuffer(ours, np.uint8).copy()
    b = np.frombuffer(ref, np.uint8).copy()
    assert not a[pads].any(), 'our padding bytes must be zero'
    a[pads] = 0
    b[pads] = 0
    diff = np.flatnonzero(a != b)
    assert diff.size == 0, f'bytes differ at offsets {diff[:10].tolist()}'


def random_segments(n, seed=0):
    rng = np.random.default_rng(seed)
    seg = rng.uniform(-5, 5, (n, 2, 3))
    col = rng.random((n, 2, 4)).astype(np.float32)
    return seg, col


@pytest.mark.parametrize('n', [0, 1, 1000])
def test_segments_byte_identical_for_every_string_alignment(n):
    seg, col = random_segments(n, seed=n)
    for flen in range(10):
        for nlen in range(10):
            if n == 1000 and (flen + nlen) % 3:
                continue  # every length still appears; keeps the big case fast
            fid, ns = LETTERS[:flen], LETTERS[::-1][:nlen]
            ref = serialize_message(MarkerArray(markers=[ros_line_list(seg, col, fid, ns)]))
            ours = mk.encode_segments(seg, col, fid, (7, 123), ns, 0.02)
            assert_same_bytes(ours, ref)


def test_segments_split_over_markers_match_rclpy_and_keep_order():
    seg, col = random_segments(10, seed=3)
    ours = mk.encode_segments(seg, col, 'map', (1, 2), 'segments', 0.05, marker_id=4,
                              max_segments_per_marker=4)
    ref = MarkerArray(markers=[
        ros_line_list(seg[a:b], col[a:b], 'map', 'segments', (1, 2), 0.05, 4 + k)
        for k, (a, b) in enumerate([(0, 4), (4, 8), (8, 10)])])
    assert_same_bytes(ours, serialize_message(ref))
    dec = mk.decode_marker_array(ours)
    assert [m.id for m in dec] == [4, 5, 6]
    np.testing.assert_array_equal(np.concatenate([m.points for m in dec]), seg.reshape(-1, 3))


def full_marker(i):
    """A Marker with every field set to something distinctive."""
    m = Marker(ns='n' * i, id=-i, type=Marker.TRIANGLE_LIST, action=Marker.MODIFY,
               frame_locked=bool(i % 2), texture_resource='tex://' + 'r' * i,
               text='héllo ' * i, mesh_resource='package://m' * (i % 3),
               mesh_use_embedded_materials=True)
    m.header.frame_id = 'f' * (i + 1)
    m.header.stamp.sec, m.header.stamp.nanosec = 10 + i, 999_999_999 - i
    m.pose.position = Point(x=1.5 * i, y=-2.0, z=3.25)
    m.pose.orientation.x, m.pose.orientation.w = 0.6, 0.8
    m.scale.x, m.scale.y, m.scale.z = 0.1, 0.2, 0.3 * i
    m.color = ColorRGBA(r=0.1, g=0.2, b=0.3, a=0.4)
    m.lifetime = Duration(sec=i, nanosec=5 * i)
    m.points = [Point(x=float(k), y=float(-k), z=0.5 * k) for k in range(3 * i)]
    m.colors = [ColorRGBA(r=0.5, g=0.25, b=0.125, a=1.0)] * (3 * i)
    m.texture.header.frame_id = 'cam' * i
    m.texture.header.stamp.sec = 3
    m.texture.format = 'png' if i else ''
    m.texture.data = bytes(range(i * 5))
    m.uv_coordinates = [UVCoordinate(u=0.25 * k, v=1.0 - 0.25 * k) for k in range(i)]
    m.mesh_file.filename = 'mesh.dae' * (i % 2)
    m.mesh_file.data = bytes([7]) * (i * 3)
    return m


def to_marker_data(m):
    return mk.MarkerData(
        frame_id=m.header.frame_id, stamp_sec=m.header.stamp.sec,
        stamp_nanosec=m.header.stamp.nanosec, ns=m.ns, id=m.id, type=m.type, action=m.action,
        position=[m.pose.position.x, m.pose.position.y, m.pose.position.z],
        orientation=[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                     m.pose.orientation.w],
        scale=[m.scale.x, m.scale.y, m.scale.z],
        color=np.array([m.color.r, m.color.g, m.color.b, m.color.a], np.float32),
        lifetime_sec=m.lifetime.sec, lifetime_nanosec=m.lifetime.nanosec,
        frame_locked=m.frame_locked,
        points=np.array([[p.x, p.y, p.z] for p in m.points]).reshape(-1, 3),
        colors=np.array([[c.r, c.g, c.b, c.a] for c in m.colors], np.float32).reshape(-1, 4),
        texture_resource=m.texture_resource, texture_stamp_sec=m.texture.header.stamp.sec,
        texture_stamp_nanosec=m.texture.header.stamp.nanosec,
        texture_frame_id=m.texture.header.frame_id, texture_format=m.texture.format,
        texture_data=np.frombuffer(bytes(m.texture.data), np.uint8),
        uv_coordinates=np.array([[c.u, c.v] for c in m.uv_coordinates],
                                np.float32).reshape(-1, 2),
        text=m.text, mesh_resource=m.mesh_resource, mesh_filename=m.mesh_file.filename,
        mesh_data=np.frombuffer(bytes(m.mesh_file.data), np.uint8),
        mesh_use_embedded_materials=m.mesh_use_embedded_materials)


def test_general_encoder_matches_rclpy_with_every_field_and_several_markers():
    ros = [full_marker(i) for i in range(6)]
    ref = serialize_message(MarkerArray(markers=ros))
    assert_same_bytes(mk.encode_marker_array([to_marker_data(m) for m in ros]), ref)
    assert_same_bytes(mk.encode_marker_array(mk.decode_marker_array(ref)), ref)  # round trip
    assert_same_bytes(mk.encode_marker_array([]), serialize_message(MarkerArray()))


def test_decode_rclpy_bytes_gives_every_field():
    ros = [full_marker(i) for i in range(6)]
    dec = mk.decode_marker_array(serialize_message(MarkerArray(markers=ros)))
    assert len(dec) == 6
    for m, d in zip(ros, dec, strict=True):
        want = to_marker_data(m)
        for name in want.__dataclass_fields__:
            got, exp = getattr(d, name), getattr(want, name)
            if isinstance(exp, (np.ndarray, list)):
                np.testing.assert_array_equal(got, np.asarray(exp), err_msg=name)
            else:
                assert got == exp, name
    assert dec[5].points.dtype == np.float64 and dec[5].points.shape == (15, 3)
    assert dec[5].colors.dtype == np.float32 and dec[5].colors.shape == (15, 4)
    assert dec[5].text == 'héllo ' * 5


def test_decode_segments_is_a_read_only_view_of_the_buffer():
    seg, col = random_segments(300, seed=9)
    buf = serialize_message(MarkerArray(markers=[ros_line_list(seg, col, 'map', 'segments')]))
    (m,) = mk.decode_marker_array(buf)
    np.testing.assert_array_equal(m.points.reshape(-1, 2, 3), seg)
    np.testing.assert_array_equal(m.colors.reshape(-1, 2, 4), col)
    assert m.points.base is not None and not m.points.flags.writeable
    assert (m.frame_id, m.ns, m.type, m.stamp_sec, m.stamp_nanosec) == ('map', 'segments', 5,
                                                                        7, 123)


def test_rclpy_reads_our_bytes_back():
    seg, col = random_segments(50, seed=5)
    msg = deserialize_message(mk.encode_segments(seg, col, 'odom', (5, 6), 'ns', 0.5),
                              MarkerArray)
    m = msg.markers[0]
    assert m.header.frame_id == 'odom' and m.type == Marker.LINE_LIST and m.scale.x == 0.5
    assert len(m.points) == len(m.colors) == 100
    assert (m.points[3].x, m.points[3].y, m.points[3].z) == tuple(seg[1, 1])


def test_every_truncation_raises_codec_error():
    buf = serialize_message(MarkerArray(markers=[full_marker(2), full_marker(1)]))
    assert len(mk.decode_marker_array(buf)) == 2  # rclpy adds no trailing padding
    for cut in range(len(buf)):
        with pytest.raises(mk.CodecError):
            mk.decode_marker_array(buf[:cut])


def test_corrupt_buffers_raise_codec_error_never_another_exception():
    good = serialize_message(MarkerArray(markers=[full_marker(3), full_marker(2)]))
    rng = np.random.default_rng(1)
    raised = 0
    for _ in range(1500):
        b = bytearray(good)
        for pos in rng.integers(0, len(b), rng.integers(1, 4)):
            b[pos] = rng.integers(0, 256)
        try:
            mk.decode_marker_array(bytes(b))
        except mk.CodecError:
            raised += 1
    assert raised > 100  # many corruptions are detectable; none escape as another error


@pytest.mark.parametrize('buf, what', [
    (b'', 'shorter than the header'),
    (b'\x00\x00\x00\x00\x01\x00\x00\x00', 'encapsulation'),  # big endian
    (b'\x00\x01\x00\x00\xff\xff\xff\x7f', 'cannot fit'),
    (mk.CDR_LE_HEADER + b'\x00\x00\x00\x00' + b'\x00' * 20, 'left after'),
])
def test_bad_headers_name_the_problem(buf, what):
    with pytest.raises(mk.CodecError, match=what):
        mk.decode_marker_array(buf)


def test_huge_sequence_count_is_rejected_before_allocating():
    seg, col = random_segments(2)
    b = bytearray(mk.encode_segments(seg, col, 'map', (0, 0), 'segments', 0.02))
    # Overwrite the points count (right after frame_locked) with 2**31.
    off = mk.padding_offsets(bytes(b))
    count_at = next(o for o in range(off[0], len(b)) if b[o:o + 4] == b'\x04\x00\x00\x00')
    b[count_at:count_at + 4] = (2 ** 31).to_bytes(4, 'little')
    with pytest.raises(mk.CodecError, match='claims'):
        mk.decode_marker_array(bytes(b))


def test_encode_rejects_wrong_shapes():
    with pytest.raises(ValueError):
        mk.encode_segments(np.zeros((3, 3)), np.zeros((3, 2, 4), np.float32))
    with pytest.raises(ValueError):
        mk.encode_marker_array([mk.MarkerData(points=np.zeros((4, 2)))])


def test_setpoint_parsers_match_rclpy():
    for k in range(10):
        msg = PointStamped()
        msg.header.frame_id = LETTERS[:k]
        msg.point.x, msg.point.y, msg.point.z = 1.5, -2.25, 1e-3 * k
        assert parse_point_stamped(serialize_message(msg)) == (LETTERS[:k],
                                                               (1.5, -2.25, 1e-3 * k))
    assert parse_float64(serialize_message(Float64(data=2.75))) == 2.75
    with pytest.raises(mk.CodecError):
        parse_point_stamped(serialize_message(PointStamped())[:-4])


def test_colors_tail_dimmer_than_head_in_every_mode():
    n = 50
    rng = np.random.default_rng(2)
    vals = dict(age=rng.integers(0, 100, n), life=rng.integers(1, 100, n),
                v=rng.normal(0, 3, (n, 3)), m=rng.uniform(0.7, 1.3, n))
    for mode in pc.COLOR_MODES:
        c = pc.segment_colors(mode, n, **vals)
        assert c.shape == (n, 2, 4) and c.dtype == np.float32
        assert np.all(c[:, 0, :3] < c[:, 1, :3]) and np.all(c[:, 0, 3] < c[:, 1, 3])
        assert np.all((c >= 0) & (c <= 1))
    with pytest.raises(ValueError, match='rainbow'):
        pc.segment_colors('rainbow', n, **vals)


def test_color_ramp_follows_the_value():
    age = np.array([0, 50, 100])
    c = pc.segment_colors('age', 3, age=age, life=100 - age)
    np.testing.assert_allclose(c[:, 1, :3], pc.ramp([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(c[0, 1, :3], [1.0, 1.0, 0.85], atol=1e-6)  # new: white-yellow
    fast = pc.segment_colors('speed', 2, v=np.array([[0.0, 0, 0], [100.0, 0, 0]]))
    np.testing.assert_allclose(fast[1, 1, :3], pc.ramp([1.0])[0])
    heavy = pc.segment_colors('mass', 2, m=np.array([0.7, 1.3]), mass_range=(0.7, 1.3))
    np.testing.assert_allclose(heavy[:, 1, :3], pc.ramp([0.0, 1.0]))
    uni = pc.segment_colors('uniform', 2)
    np.testing.assert_allclose(uni[:, 1, :3], [pc.UNIFORM_RGB] * 2)


@pytest.mark.skipif(not numba_available(), reason='numba is not installed')
@pytest.mark.parametrize('mode', ['age', 'speed', 'mass'])
def test_numba_color_rows_equal_the_numpy_reference(mode):
    n = 200_000
    rng = np.random.default_rng(5)
    life = rng.integers(0, 500, n).astype(np.int32)
    vals = dict(age=rng.integers(0, 500, n).astype(np.int32), life=life,
                v=(rng.normal(0, 4, (3, n))).T, m=rng.uniform(0.5, 1.5, n), speed_scale=8.0,
                mass_range=(0.7, 1.3))
    vals['v'][:3] = [np.nan, np.inf, -np.inf]  # clipped as the reference clips them
    vals['m'][:2] = [np.nan, np.inf]
    life[:5] = 0
    ref = pc.color_rows(mode, **vals)
    out = np.full(n, -1, np.intp)
    fast = pc.color_rows(mode, out=out, use_numba=True, **vals)
    assert fast is out  # written in place
    np.testing.assert_array_equal(fast, ref)
    assert ref.min() >= 0 and ref.max() <= pc.LUT_SIZE - 1 and len(np.unique(ref)) > 100
    assert pc.color_rows('uniform', out=out, use_numba=True) is None
