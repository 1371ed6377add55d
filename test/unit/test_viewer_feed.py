"""The viewer's feed: raw bytes in, newest decoded frame out, bad bytes rejected (no ROS)."""

import numpy as np
import pytest

from particle_sim.viewer.feed import STALE_AFTER, Feed
from particle_sim.viewer.render import demo_scene as d
from particle_sim.wire.markers import encode_marker_array, encode_segments


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def segments_bytes(n, x=0.0, frame_id='map'):
    seg = np.zeros((n, 2, 3))
    seg[:, 1, 0] = x + np.arange(n)
    colors = np.ones((n, 2, 4), np.float32)
    return encode_segments(seg, colors, frame_id=frame_id)


@pytest.fixture
def feed():
    clock = Clock()
    logs = []
    f = Feed(['a/segments', 'b/segments'], warn=lambda m: logs.append(('warn', m)),
             info=lambda m: logs.append(('info', m)), clock=clock, threaded_layers=False)
    f.test_clock, f.test_logs = clock, logs
    return f


def test_newest_frame_wins_and_undrawn_frames_are_not_decoded(feed):
    feed.on_segments('a/segments', segments_bytes(3, x=0))
    for k in range(1, 6):  # arrive faster than the loop draws: kept raw, newest wins
        feed.on_segments('a/segments', segments_bytes(5, x=10 * k))
    assert feed.frames == 1 and feed.received == 6
    seg, version, _ = feed.take(-1)
    assert seg.count == 3
    assert seg.points.dtype == np.float32 and seg.colors.dtype == np.float32
    again, v2, _ = feed.take(version)
    assert again is None and v2 == version
    feed.catch_up()  # the ROS thread's timer: the loop took its frame, decode the newest
    seg, version, _ = feed.take(version)
    assert seg.count == 5 and seg.points[1, 0] == 50.0 and feed.frames == 2
    feed.on_segments('a/segments', segments_bytes(2))  # the loop is waiting: decoded at once
    assert feed.take(version)[0].count == 2


def test_shards_are_drawn_together_and_a_stopped_shard_drops_out(feed):
    feed.on_segments('a/segments', segments_bytes(3))
    feed.on_segments('b/segments', segments_bytes(4, x=100))
    seg, version, _ = feed.take(-1)
    assert seg.count == 7 and seg.points[7, 0] == 100.0  # a's first, then b's
    feed.test_clock.t += STALE_AFTER + 0.5
    feed.on_segments('b/segments', segments_bytes(4, x=200))
    seg, version, _ = feed.take(version)
    assert seg.count == 4 and seg.points[1, 0] == 200.0


def test_malformed_bytes_are_rejected_with_a_throttled_warning(feed):
    good = segments_bytes(2)
    for bad in (good[:-7], b'\x01\x00\x00\x00' + good[4:], b'', b'garbage' * 10):
        feed.on_segments('a/segments', bad)
    assert feed.rejected == 4
    warns = [m for kind, m in feed.test_logs if kind == 'warn']
    assert len(warns) == 1 and 'malformed' in warns[0] and 'a/segments' in warns[0]
    feed.on_segments('a/segments', good)  # and it keeps working
    assert feed.take(-1)[0].count == 2


def test_no_data_is_reported_then_recovers(feed):
    feed.on_segments('a/segments', segments_bytes(1))
    assert feed.stale_for() == 0.0
    feed.test_clock.t += 3.2
    assert feed.stale_for() == pytest.approx(3.2)
    assert any('no data for 3 s' in m for _, m in feed.test_logs)
    feed.on_segments('a/segments', segments_bytes(1))
    assert feed.stale_for() == 0.0
    assert feed.test_logs[-1][0] == 'info' and 'again' in feed.test_logs[-1][1]


def test_start_up_waits_longer_before_saying_no_data(feed):
    feed.test_clock.t += 3.2  # discovery and GL set-up: not yet "no data"
    assert feed.stale_for() == 0.0
    assert not any('no data' in m for _, m in feed.test_logs)
    feed.test_clock.t += 2.0
    assert feed.stale_for() == pytest.approx(5.2)
    assert any('no data for 5 s' in m for _, m in feed.test_logs)


def test_scene_layers_follow_deleteall_and_skip_foreign_frames(feed):
    feed.on_scene(encode_marker_array(d.scene_markers()))
    _, _, layers = feed.take(-1)
    spheres = layers['scene'].instances['sphere']
    assert len(spheres) == 5  # 4 obstacles and the attractor
    # Republished without obstacles (DELETEALL first): they go away.
    feed.on_scene(encode_marker_array([m for m in d.scene_markers() if m.ns != 'obstacles']))
    assert len(feed.take(-1)[2]['scene'].instances['sphere']) == 1
    feed.on_segments('a/segments', segments_bytes(2, frame_id='odom'))
    assert feed.take(-1)[0].count == 0
    assert any("frame(s) odom" in m for _, m in feed.test_logs)


def test_layers_over_the_caps_are_refused_whole_and_the_last_good_ones_stay(feed):
    from particle_sim.viewer import layers as L
    from particle_sim.wire.markers import SPHERE_LIST, MarkerData

    def spheres(n):
        return encode_marker_array([MarkerData(ns='s', type=SPHERE_LIST,
                                               points=np.zeros((n, 3)), scale=np.ones(3))])

    feed.on_scene(encode_marker_array(d.scene_markers()))
    assert len(feed.take(-1)[2]['scene'].instances['sphere']) == 5
    too_many = spheres(L.MAX_LAYER_INSTANCES + 1)  # under the byte cap, over the instances
    assert len(too_many) < L.MAX_LAYER_BYTES
    feed.on_scene(too_many)
    assert 'scene' not in feed.take(-1)[2]
    assert feed.rejections.counts() == {'scene/markers': 1}
    feed.on_scene(b'\x00\x01\x00\x00' + (L.MAX_LAYER_MARKERS + 1).to_bytes(4, 'little')
                  + bytes(64))
    feed.on_curve(spheres(2_000_000))  # 48 MB: refused on its size, never decoded
    assert feed.rejections.counts() == {'scene/markers': 2, 'curve/markers': 1}
    warns = [m for kind, m in feed.test_logs if kind == 'warn']
    assert any('mesh instances' in w and '[1 rejected on scene/markers' in w for w in warns)
    assert any("viewer's cap of" in w and 'curve/markers' in w for w in warns)
    # Within the caps it is drawn, on top of what the layer kept.
    feed.on_scene(spheres(L.MAX_LAYER_INSTANCES - 20))
    assert len(feed.take(-1)[2]['scene'].instances['sphere']) == L.MAX_LAYER_INSTANCES - 15


def test_layers_are_decoded_and_built_off_the_calling_thread():
    import threading

    from particle_sim.wire.markers import decode_marker_array

    threads = []
    gate = threading.Event()

    def slow_decode(buf):
        name = threading.current_thread().name
        threads.append(name)
        if name == 'viewer-layers':
            gate.wait(5.0)  # a layer that takes as long as the test wants to decode
        return decode_marker_array(buf)

    f = Feed(['a/segments'], warn=lambda m: None, info=lambda m: None, decode=slow_decode)
    f.on_scene(encode_marker_array(d.scene_markers()))  # returns at once: the worker decodes
    f.on_segments('a/segments', segments_bytes(3))  # the segments go on meanwhile
    seg, _, layers = f.take(-1)
    assert seg.count == 3 and not layers and not gate.is_set()
    gate.set()
    assert f.layers.wait_idle(5.0)
    assert 'viewer-layers' in threads
    assert len(f.take(-1)[2]['scene'].instances['sphere']) == 5
    f.layers.stop()


def test_segment_frames_that_cannot_be_drawn_are_counted_per_topic(feed):
    from particle_sim.wire.markers import SPHERE, MarkerData

    seg = np.zeros((2, 2, 3))
    nan = seg.copy()
    nan[1, 1, 2] = np.nan
    odd = MarkerData(ns='segments', type=5, points=np.zeros((3, 3)))
    for buf in (encode_segments(nan, np.ones((2, 2, 4), np.float32)),
                encode_marker_array([odd]),
                encode_marker_array([MarkerData(type=SPHERE)])):
        feed.on_segments('a/segments', buf)
        feed.take(-1)
    feed.on_segments('b/segments', segments_bytes(2, frame_id='odom'))
    assert feed.rejections.counts() == {'a/segments': 3, 'b/segments': 1}
    warns = [m for kind, m in feed.test_logs if kind == 'warn' and 'segments frame' in m]
    assert len(warns) == 2  # throttled per topic: one each
    assert 'not finite' in warns[0] and '[1 rejected on a/segments since start' in warns[0]
    level, message, values = feed.status()
    values = dict(values)
    assert level == 'warn' and values['rejected_frames'] == 4
    assert values['rejected_frames[a/segments]'] == 3
    assert feed.status()[0] == 'ok'  # a new window without rejections


def cloud_bytes(n, x=0.0, frame_id='map', disp_mm=(0, 0, 0)):
    from particle_sim.wire.cloud import CloudFrame

    f = CloudFrame(n, frame_id)
    f.head[:, 0] = x + np.arange(n)
    f.disp[:] = disp_mm
    f.rgb[:] = 0xFFFF0000  # red
    return f.buffer.tobytes()


def test_clouds_and_segments_are_drawn_together_and_clouds_rejected_like_segments():
    logs = []
    f = Feed(['a/cloud', 'b/segments'], warn=lambda m: logs.append(m), info=lambda m: None,
             clock=Clock(), threaded_layers=False)
    f.on_cloud('a/cloud', cloud_bytes(3, disp_mm=(500, 0, 0)))
    f.on_segments('b/segments', segments_bytes(2, x=100))
    seg, version, _ = f.take(-1)
    assert seg.count == 5  # the cloud's three first, in topic order, then the segments
    np.testing.assert_allclose(seg.points[0:6:2, 0], [-0.5, 0.5, 1.5], atol=1e-6)  # starts
    np.testing.assert_array_equal(seg.points[1:6:2, 0], [0, 1, 2])  # heads
    np.testing.assert_array_equal(seg.colors[1], [1, 0, 0, 1])  # the packed head colour
    np.testing.assert_allclose(seg.colors[0], [89 / 255, 0, 0, 38 / 255], atol=1e-7)  # tail
    bad = [cloud_bytes(3)[:-30], b'\x00\x01\x00\x00' + b'\xff' * 40,
           cloud_bytes(2, frame_id='odom')]
    nan = bytearray(cloud_bytes(2))
    nan[-1 - 44:-1 - 40] = np.float32(np.nan).tobytes()  # x of the first point
    for buf in bad + [bytes(nan)]:
        f.take(version)  # the loop took the last frame: the next is decoded at once
        f.on_cloud('a/cloud', buf)
    assert f.rejections.counts() == {'a/cloud': 4}
    assert any('rejected a malformed PointCloud2' in m for m in logs)
    assert f.take(version)[0] is None, 'the last good frame stays'


def test_diagnostics_give_the_stamp_of_the_frame_decoded_last(feed):
    from particle_sim.wire.cloud import CloudFrame

    assert dict(feed.status()[2])['particles_stamp'] == ''
    seg = np.zeros((2, 2, 3))
    colors = np.ones((2, 2, 4), np.float32)
    feed.on_segments('a/segments', encode_segments(seg, colors, stamp=(7, 250_000_000)))
    assert dict(feed.status()[2])['particles_stamp'] == '7.250000'
    c = CloudFrame(2)
    c.set_stamp(9, 5_000)
    feed.take(-1)
    feed.on_cloud('b/segments', c.buffer.tobytes())  # any topic: the last one decoded
    assert dict(feed.status()[2])['particles_stamp'] == '9.000005'
    feed.on_cloud('b/segments', b'\x00\x01\x00\x00junk')  # rejected: the stamp stays
    assert dict(feed.status()[2])['particles_stamp'] == '9.000005'
