"""The simulator node's two particle topics as published: the same step, each only while read.

The bytes come over DDS from a running ``simulator``. The cloud is read the way any ROS tool
reads it (``rclpy.serialization.deserialize_message``, then numpy over the message's own field
table), the segments by rclpy too; frames of the same step (same stamp) must agree: heads
within float32 of the segments' float64 ends, starts within the documented 0.5 mm.
"""

import os

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from conftest import REPO
from particle_sim.transport import qos

PARAMS = os.path.join(REPO, 'config', 'params.yaml')
NUMPY_OF = {7: 'f4', 6: 'u4', 3: 'i2'}
N = 3000


def field_table_decode(msg):
    """(N, 3) heads, (N, 3) displacements [m] and (N,) rgb, by the message's field table."""
    dtype = np.dtype({'names': [f.name for f in msg.fields],
                      'formats': ['<' + NUMPY_OF[f.datatype] for f in msg.fields],
                      'offsets': [f.offset for f in msg.fields], 'itemsize': msg.point_step})
    pts = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype, msg.width)
    head = np.column_stack([pts['x'], pts['y'], pts['z']]).astype(np.float64)
    disp = 1e-3 * np.column_stack([pts['dx_mm'], pts['dy_mm'], pts['dz_mm']])
    return head, disp, pts['rgb']


def stamp(header):
    return header.stamp.sec, header.stamp.nanosec


def test_published_cloud_and_segments_of_a_step_agree_and_each_is_built_only_when_read(ros):
    diags = []
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.DIAGNOSTICS)
    ros.start('simulator', '--ros-args', '--params-file', PARAMS, '-p',
              f'particle_count:={N}')

    def physics(key):
        for msg in reversed(diags):
            for st in msg.status:
                if st.name.startswith('/simulator'):
                    return {kv.key: kv.value for kv in st.values}.get(key)
        return None

    # Nobody reads either topic: no frames of either are built (the windows say 0 a second).
    ros.spin_until(lambda: physics('steps_total') and int(physics('steps_total')) > 60, 30,
                   'the simulator stepping')
    ros.spin_for(2.2)
    assert physics('cloud_frames_per_s') == '0.0' and physics('segments_frames_per_s') == '0.0'
    assert float(physics('step_rate_hz')) > 0

    clouds, segs = {}, {}
    ros.node.create_subscription(PointCloud2, 'particles/cloud',
                                 lambda b: clouds.setdefault(len(clouds), b), qos.keep_last(50),
                                 raw=True)
    ros.spin_until(lambda: len(clouds) >= 5, 30, 'cloud frames')
    ros.spin_for(2.2)
    # The cloud only: its frames are built, the segments' still not.
    assert float(physics('cloud_frames_per_s')) > 10 and physics('segments_subscribers') == '0'
    assert physics('segments_frames_per_s') == '0.0'

    ros.node.create_subscription(MarkerArray, 'particles/segments',
                                 lambda b: segs.setdefault(len(segs), b), qos.keep_last(50),
                                 raw=True)
    ros.spin_until(lambda: len(segs) >= 20, 30, 'segments frames')
    cloud_msgs = [deserialize_message(b, PointCloud2) for b in list(clouds.values())[-40:]]
    seg_msgs = [deserialize_message(b, MarkerArray) for b in list(segs.values())[-20:]]
    by_stamp = {stamp(m.header): m for m in cloud_msgs}
    pairs = [(by_stamp[stamp(s.markers[0].header)], s) for s in seg_msgs
             if stamp(s.markers[0].header) in by_stamp]
    assert len(pairs) >= 5, 'too few steps seen on both topics'
    for c, s in pairs:
        assert (c.header.frame_id, c.height, c.width, c.point_step) == ('map', 1, N, 22)
        marker = s.markers[0]
        pts = np.array([(p.x, p.y, p.z) for p in marker.points]).reshape(N, 2, 3)
        head, disp, rgb = field_table_decode(c)
        np.testing.assert_array_equal(head, pts[:, 1].astype(np.float32))
        err = np.abs((head - disp) - pts[:, 0])
        assert err.max() <= 0.5e-3 + 1e-5, f'start off by {err.max() * 1e3:.3f} mm'
        head_rgb = np.array([(col.r, col.g, col.b) for col in marker.colors[1::2]])
        packed = np.column_stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255]) / 255.0
        assert np.abs(packed - head_rgb).max() <= 0.5 / 255 + 1e-6
        assert (rgb >> 24 == 0xFF).all()
    moving = np.abs(pts[:, 1] - pts[:, 0]).max(axis=1) > 0.01
    assert moving.mean() > 0.3, 'the frames carry real motion'
