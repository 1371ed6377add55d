"""Each role's Fast DDS profile in use: processes talking with the profile their role picks."""

import subprocess
import sys

import pytest

from particle_sim.transport.dds import PROFILE_ENV_VARS, PROFILES, profile_path

LISTENER = """
import time
from particle_sim.transport.dds import apply_fastdds_profile
apply_fastdds_profile()  # shared memory and UDP, like the simulator and the viewer
import rclpy
from geometry_msgs.msg import PointStamped
rclpy.init()
node = rclpy.create_node('listener')
got = []
node.create_subscription(PointStamped, 'setpoints/emitter', got.append, 10)
end = time.monotonic() + 40
while len(got) < 5 and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(len(got), flush=True)
"""


def test_curve_animator_talks_over_udp_and_maps_no_shared_memory(ros):
    """With SUBNET discovery (the ROS default) the animator's UDP-only profile holds: it maps
    none of the other nodes' 64 MB segments, and a shared-memory node still hears it."""

    env = ros.env(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    for var in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env.pop(var, None)  # each process picks its own profile
    anim = ros.start('curve_animator', env=env)
    out = subprocess.run([sys.executable, '-c', LISTENER], env=env, capture_output=True,
                         text=True, timeout=90)
    assert out.stdout.strip() == '5', (out.stdout, out.stderr, ros.logs())
    maps = open(f'/proc/{anim.pid}/maps').read()
    # segment names: fastrtps_* with Fast DDS 2 (Jazzy), fastdds_* with 3 (Kilted)
    assert not any(f'/dev/shm/{p}_' in maps for p in ('fastrtps', 'fastdds')), \
        'the animator maps a shared-memory segment'
    # and it says so at start-up, in its one tuning line
    assert f'process tuning: Fast DDS profile {profile_path("udp")} (role udp)' in ros.logs()


RECEIVER = """
import sys, time
from particle_sim.transport.dds import apply_fastdds_profile
print(apply_fastdds_profile(role='reader'), flush=True)
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray
rclpy.init()
node = rclpy.create_node('small_receiver')
sizes = []
node.create_subscription(MarkerArray, 'particles/segments', lambda b: sizes.append(len(b)),
                         QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE), raw=True)
end = time.monotonic() + 40
while len(sizes) < 5 and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
print(len(sizes), min(sizes) if sizes else 0, flush=True)
"""


def test_reader_profile_nodes_receive_frames_bigger_than_their_segment(ros):
    """A sender's segment holds what it sends, so a reader-profile node (4 MB segment) still
    gets 4.8 MB frames from the simulator (64 MB segment)."""

    sim = ros.start('simulator', '--ros-args', '-p', 'particle_count:=60000',
                    '-p', 'step_rate:=10.0')
    env = ros.env()
    for var in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        env.pop(var, None)
    out = subprocess.run([sys.executable, '-c', RECEIVER], env=env, capture_output=True,
                         text=True, timeout=90)
    lines = out.stdout.split('\n')
    assert lines[0] == profile_path('reader'), out.stderr
    count, smallest = map(int, lines[1].split())
    assert count == 5 and smallest > 4 * 2**20, (out.stdout, ros.logs())  # > the segment
    # The simulator's Fast DDS (2.x or 3.x) applied its profile: a 64 MB segment, not 0.5 MB.
    assert max(shm_segment_sizes(sim.pid)) >= 64 * 2**20, ros.logs()


def shm_segment_sizes(pid):
    """Sizes [bytes] of the Fast DDS shared-memory segments process ``pid`` maps."""
    sizes = [0]
    for line in open(f'/proc/{pid}/maps'):
        parts = line.split()
        if len(parts) >= 6 and parts[5].startswith(('/dev/shm/fastrtps_', '/dev/shm/fastdds_')):
            lo, hi = (int(x, 16) for x in parts[0].split('-'))
            sizes.append(hi - lo)
    return sizes


PARSE = """
import sys
from particle_sim.transport.dds import apply_fastdds_profile
print(apply_fastdds_profile(role=sys.argv[1]), flush=True)
import rclpy
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray
from particle_sim.transport import qos
rclpy.init()
node = rclpy.create_node('profile_parse')
node.create_publisher(PointCloud2, 'particles/cloud', qos.CLOUD)
node.create_publisher(MarkerArray, 'particles/segments', qos.SEGMENTS)
node.create_subscription(PointCloud2, 'particles/cloud', lambda m: None, qos.CLOUD_READER)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.parametrize('role', sorted(PROFILES))
def test_this_distros_fast_dds_takes_every_profile_without_an_error(ros, role):
    """Fast DDS drops a whole profile file, with an ``[XMLPARSER Error]`` line, for one element
    its version does not know; the topic-named writer profiles are loaded with the writers."""
    env = ros.env()
    for var in PROFILE_ENV_VARS:
        env.pop(var, None)
    out = subprocess.run([sys.executable, '-c', PARSE, role], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[0] == profile_path(role)
    assert 'Error' not in out.stdout + out.stderr, out.stderr[-2000:]
