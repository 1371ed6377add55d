"""The viewer node headless: its own parameters, bad bytes on the wire, start-up errors."""

import os
import subprocess

from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from conftest import BIN, wait_for
from particle_sim.wire.cloud import CloudFrame


def test_parameters_garbage_and_no_data(ros, tmp_path):
    import numpy as np

    # A namespace of our own: even a stray node in the same domain cannot answer for ours.
    ns = f'/viewer_test_{os.getpid()}'
    viewer = ros.start('viewer', '--ros-args', '-r', f'__ns:={ns}', '-p', 'headless:=true',
                       '-p', 'width:=160', '-p', 'height:=120', '-p', 'frame_interval:=0.3',
                       '-p', f'output_dir:={tmp_path}')
    client = AsyncParameterClient(ros.node, f'{ns}/viewer')
    ros.spin_until(client.services_are_ready, 30.0, 'the viewer parameter services')

    def set_one(name, value):
        fut = client.set_parameters([Parameter(name, value=value)])
        ros.spin_until(fut.done, 10.0, f'setting {name}')
        return fut.result().results[0]

    for name, value, words in (('render_mode', 'dots', 'lines, billboards'),
                               ('background', 'nope', 'background'),
                               ('point_size', 100.0, '64')):
        res = set_one(name, value)
        assert not res.successful and words in res.reason, (name, res.reason)
    assert set_one('render_mode', 'billboards').successful
    assert set_one('background', '#203040').successful

    # Garbage on the cloud topic: rejected with a warning, and the node carries on.
    pub = ros.node.create_publisher(PointCloud2, f'{ns}/particles/cloud',
                                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 20.0, 'the viewer subscription')
    good = CloudFrame(3).buffer.tobytes()
    for _ in range(5):
        pub.publish(good[:-9])
        ros.spin_for(0.05)

    def logged(text):
        viewer.log.seek(0)
        return text in viewer.log.read()

    ros.spin_until(lambda: logged('malformed'), 10.0, 'the malformed-bytes warning')
    ros.spin_until(lambda: logged('no data for'), 10.0, 'the no-data warning')
    pub.publish(good)
    ros.spin_until(lambda: logged('arriving again'), 10.0, 'the recovery message')
    assert viewer.poll() is None, ros.logs()
    # The new background shows in the frames: the corner pixel is #203040.
    from PIL import Image

    frames = wait_for(lambda: sorted(tmp_path.glob('frame_*.png'))[-3:-1] or None, 10.0,
                      what='frames')
    corner = np.asarray(Image.open(frames[-1]).convert('RGB'))[-1, -1]
    assert corner.tolist() == [0x20, 0x30, 0x40]
    assert ros.stop(viewer) == 0, ros.logs()


def test_bad_start_up_value_is_one_line_and_exit_2(ros):
    res = subprocess.run([f'{BIN}/viewer', '--ros-args', '-p', 'headless:=true',
                          '-p', 'background:=purple'], env=ros.env(), capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and 'background' in err[0] and 'Traceback' not in res.stderr
