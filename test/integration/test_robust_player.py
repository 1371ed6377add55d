"""The player's pending wait is cut short by a new ``rate`` (issue 14, class 2): a bag whose
second message is 100 s after the first, played at 0.01x, then set to 100x through the
parameter services, delivers it within about a second instead of after 10 000 s."""

import struct
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64

from fixtures.node_client import NodeClient
from particle_sim.bag.mcap import BagWriter

TYPES = get_typestore(Stores.ROS2_JAZZY)


def test_a_new_rate_cuts_the_pending_wait_short(ros, tmp_path):
    bag = str(tmp_path / 'slow')
    w = BagWriter(bag)
    w.open()
    c = w.add_connection('/robust_player/value', 'std_msgs/msg/Float64', typestore=TYPES)
    t0 = 1_700_000_000_000_000_000
    for i, value in enumerate((1.0, 2.0)):
        w.write(c, t0 + i * 100_000_000_000, b'\x00\x01\x00\x00' + struct.pack('<d', value))
    w.close()

    got = []
    ros.node.create_subscription(Float64, '/robust_player/value',
                                 lambda m: got.append((time.monotonic(), m.data)),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    proc = ros.start('player', bag, '--ros-args', '-p', 'rate:=0.01',
                     '-p', 'wait_for_subscribers:=1')
    client = NodeClient(ros, 'player', proc)
    ros.spin_until(lambda: got, 30, 'the first message')
    ros.spin_for(1.0)
    assert len(got) == 1
    t_set = time.monotonic()
    client.set_ok('rate', 100.0)
    ros.spin_until(lambda: len(got) == 2, 10, 'the second message after the new rate')
    assert got[1][1] == 2.0 and got[1][0] - t_set < 5.0, got
    ros.spin_until(lambda: proc.poll() is not None, 20, 'the player to finish')
    assert proc.returncode == 0, client.log()

