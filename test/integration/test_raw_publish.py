"""Direct rcl publishing of a reused frame, against a subscriber in the same domain."""

import ctypes

import numpy as np

from particle_sim.transport import raw_publish
from particle_sim.wire.markers import decode_marker_array
from particle_sim.wire.segment_frame import SegmentFrame


def test_raw_publisher_sends_the_buffer_unchanged_both_ways(ros):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    from particle_sim.transport.raw_publish import RawPublisher

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    got = []
    ros.node.create_subscription(MarkerArray, 'raw_test', got.append, qos, raw=True)
    pub = ros.node.create_publisher(MarkerArray, 'raw_test', qos)
    raw = RawPublisher(pub)
    assert raw.direct, 'librcl was not found: the fast path is off'
    ros.spin_until(lambda: pub.get_subscription_count() > 0, what='the subscription to match')
    f = SegmentFrame(500, 'map')
    f.points[:] = np.arange(3000).reshape(500, 2, 3)
    f.colors[:] = 0.5
    f.set_stamp(7, 8)
    raw.publish(f.buffer)
    ros.spin_until(lambda: got, what='the direct message')
    fallback = RawPublisher(pub)
    fallback._direct = False
    f.set_stamp(9, 10)
    fallback.publish(f.buffer)
    ros.spin_until(lambda: len(got) >= 2, what='both messages')
    assert got[0][:8] == f.buffer.tobytes()[:8]
    stamps = [decode_marker_array(b)[0].stamp_sec for b in got]
    assert stamps == [7, 9]
    m = decode_marker_array(got[1])[0]
    assert np.array_equal(m.points, np.arange(3000.0).reshape(1000, 3))
    assert got[1] == f.buffer.tobytes()


class _SwappedLayout(ctypes.Structure):
    """rcutils_uint8_array_t with length and capacity swapped: what a changed header looks
    like to the probe."""

    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_capacity', ctypes.c_size_t),
                ('buffer_length', ctypes.c_size_t), ('allocator', raw_publish._Allocator)]


def test_the_layout_probe_passes_here_and_fails_for_a_changed_struct(ros):
    assert raw_publish.layout_holds()
    assert not raw_publish.layout_holds(_SwappedLayout)


def test_on_a_distro_it_was_not_written_for_it_says_so_once_and_publishes_bytes(
        ros, monkeypatch):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from visualization_msgs.msg import MarkerArray

    monkeypatch.setenv('ROS_DISTRO', 'rolling')
    raw_publish.RawPublisher.forget()
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        got, lines = [], []
        ros.node.create_subscription(MarkerArray, 'raw_rolling', got.append, qos, raw=True)
        pub = ros.node.create_publisher(MarkerArray, 'raw_rolling', qos)
        raw = raw_publish.RawPublisher(pub, log=lines.append)
        assert not raw.direct
        assert lines == ['the direct rcl publish is written for jazzy and kilted, this is '
                         'rolling: publishing through rclpy publish(bytes) instead (same '
                         'bytes, one more copy)']
        ros.spin_until(lambda: pub.get_subscription_count() > 0, what='the subscription')
        f = SegmentFrame(200, 'map')
        f.points[:] = np.arange(1200).reshape(200, 2, 3)
        f.set_stamp(3, 4)
        raw.publish(f.buffer)
        ros.spin_until(lambda: got, what='the fallback message')
        assert got[0] == f.buffer.tobytes()
    finally:
        raw_publish.RawPublisher.forget()
