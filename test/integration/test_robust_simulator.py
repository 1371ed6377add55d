"""The simulator against values that cannot work and hostile setpoints (issue 14), as a process
driven through its parameter services:

- ``step_rate``: 1e-300 and 0.02 are refused with the range; at the slowest rate (0.1 Hz) the
  frozen frame still goes out twice a second, and set back to 60 Hz it steps again at once;
- ``particle_count`` is judged against the memory it needs: under a lowered address-space limit
  (``RLIMIT_AS`` in the child) 10M particles are refused with the bytes they would take, at
  start-up (one line, status 2) and on set, while counts that fit are taken and published;
- values that cannot work: more than 256 spheres, coordinates beyond 1e9 m, velocities beyond
  the speed clip, a 1 MB ``frame_id``: refused on set with the reason, nothing changes;
- setpoints: inf, 1e308, points beyond the scene bound, masses <= 0, NaN or too big, an
  ejection faster than the speed clip, truncated and garbage bytes are each refused, counted
  per topic in ``/diagnostics`` and warned about with the count; a 1 MB ``frame_id`` is logged
  cut short.
"""

import os
import resource
import subprocess
import time

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

from conftest import BIN, FIXTURES
from fixtures.node_client import NodeClient
from fixtures.setpoint_bytes import point_bytes
from particle_sim.simulation import memory
from particle_sim.wire.markers import decode_marker_array

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
AS_LIMIT = int(2.5 * 2**30)  # [bytes] the simulator's VmSize is about 1.1 GB at start


def limit_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


class Frames:
    """The segments frames the harness receives, with their arrival times."""

    def __init__(self, ros):
        self.ros, self.bufs, self.times = ros, [], []
        ros.node.create_subscription(MarkerArray, 'particles/segments', self._on, RELIABLE,
                                     raw=True)

    def _on(self, buf):
        self.bufs.append(buf)
        self.times.append(time.monotonic())

    def wait(self, k=1, timeout=20.0):
        n = len(self.bufs) + k
        self.ros.spin_until(lambda: len(self.bufs) >= n, timeout, f'{k} segment frames')
        return [decode_marker_array(b)[0].points.reshape(-1, 2, 3) for b in self.bufs[n - k:n]]


def sim(ros, *params, **popen):
    args = ['--ros-args', '-p', 'backend:=numpy']
    for p in params:
        args += ['-p', p]
    return ros.start('simulator', *args, **popen)


def test_step_rate_refuses_what_cannot_work_and_recovers_from_the_slowest(ros):
    proc = sim(ros, 'particle_count:=200', 'step_rate:=60.0')
    client = NodeClient(ros, 'simulator', proc)
    frames = Frames(ros)
    frames.wait(3, timeout=30)
    for bad in (1e-300, 0.02, 0.0, 2e4):
        res = client.set('step_rate', bad)
        assert not res.successful and 'step_rate must be' in res.reason, (bad, res.reason)
        assert 'use paused and ~/step' in res.reason or 'as fast as it can' in res.reason
    client.set_ok('step_rate', 0.1)
    ros.spin_for(0.5)
    n, t0 = len(frames.bufs), time.monotonic()
    ros.spin_for(2.5)
    assert len(frames.bufs) - n >= 4, 'under 2 Hz the frozen frame goes out twice a second'
    (held,) = frames.wait(1)
    client.set_ok('step_rate', 60.0)
    t0 = time.monotonic()
    stepped = []
    while not stepped:
        (f,) = frames.wait(1, timeout=5)
        if not np.array_equal(f, held):
            stepped.append(time.monotonic() - t0)
    assert stepped[0] < 1.0, stepped  # 1/60 s, plus DDS and a loaded machine
    frames.wait(30, timeout=5)


def test_particle_count_is_checked_against_the_memory_it_needs(ros):
    need = memory.bytes_needed(10_000_000)
    res = subprocess.run([f'{BIN}/simulator', '--ros-args', '-p', 'backend:=numpy',
                          '-p', 'particle_count:=10000000'], env=ros.env(), capture_output=True,
                         text=True, timeout=60, preexec_fn=limit_address_space)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stdout + res.stderr
    assert len(err) == 1 and f'particle_count 10000000 needs {need} bytes' in err[0], err
    assert 'address-space limit' in err[0] and 'Traceback' not in res.stderr

    proc = sim(ros, 'particle_count:=2000', preexec_fn=limit_address_space)
    client = NodeClient(ros, 'simulator', proc)
    frames = Frames(ros)
    frames.wait(2, timeout=30)
    res = client.set('particle_count', 10_000_000)
    assert not res.successful and f'needs {need} bytes' in res.reason, res.reason
    client.set_ok('particle_count', 200_000)
    ros.spin_until(lambda: len(frames.wait(1)[0]) == 200_000, 30, 'frames of 200k particles')
    client.set_ok('particle_count', 2000)
    ros.spin_until(lambda: len(frames.wait(1)[0]) == 2000, 30, 'frames of 2000 again')
    _, values = client.latest()
    assert values['failures_total'] == '0', values
    assert proc.poll() is None


def test_a_pool_that_cannot_grow_is_reported_once_counted_and_recovered_from(ros):
    """The issue's reproduction with the allocation failing in the particle pool: 20k, then
    100k (the pool cannot grow past 50k: test/fixtures/no_memory), then 2k, with a subscriber.
    The failure is logged once, counted on every step it is retried, the node steps on with
    the particles it has, and the count set back is taken at once."""
    env = ros.env(PYTHONPATH=os.path.join(FIXTURES, 'no_memory'), NO_MEMORY_ABOVE=50_000)
    proc = ros.start('simulator', '--ros-args', '-p', 'backend:=numpy',
                     '-p', 'particle_count:=20000', env=env)
    client = NodeClient(ros, 'simulator', proc)
    frames = Frames(ros)
    assert len(frames.wait(2, timeout=30)[-1]) == 20_000
    client.set_ok('particle_count', 100_000)  # it fits in memory: the check lets it through
    ros.spin_until(lambda: 'resizing the particle pool failed' in client.log(), 10,
                   'the failure logged')
    assert all(len(f) == 20_000 for f in frames.wait(10, timeout=10)), 'stepping stopped'
    status, values = client.latest()
    assert status.level == b'\x02' and 'failing: resizing the particle pool' in status.message
    assert values['particle_count'] == '20000'
    assert values['particle_count_requested'] == '100000'
    assert int(values['failures']) >= 10  # retried, and counted, on every step of the window
    client.set_ok('particle_count', 2000)
    ros.spin_until(lambda: len(frames.wait(1)[0]) == 2000, 10, 'frames of 2000')
    ros.spin_until(lambda: client.latest()[0].level == b'\x00', 10, 'an OK status again')
    log = client.log()
    assert log.count('resizing the particle pool failed') == 1, log[-2000:]
    assert 'resizing the particle pool works again after' in log
    assert proc.poll() is None


def test_every_refused_setpoint_is_counted_per_topic_and_warned_with_the_count(ros):
    proc = sim(ros, 'particle_count:=300', 'step_rate:=30.0', 'lifetime_range:=[2, 4]')
    client = NodeClient(ros, 'simulator', proc)
    frames = Frames(ros)
    frames.wait(2, timeout=30)
    pubs = {k: ros.node.create_publisher(t, f'setpoints/{k}', RELIABLE) for k, t in (
        ('emitter', PointStamped), ('mass', Float64), ('ejection', Vector3Stamped))}
    for k, p in pubs.items():
        ros.spin_until(lambda p=p: p.get_subscription_count() > 0, 20, f'setpoints/{k}')

    # A good point with a 1 MB frame id: taken, and the warning shows the name cut short.
    huge = 'f' * 1_000_000
    pubs['emitter'].publish(point_bytes(1.0, 2.0, 0.5, huge))
    ros.spin_until(lambda: "taken as 'map'" in client.log(), 10, 'the frame warning')
    (line,) = [ln for ln in client.log().splitlines() if "taken as 'map'" in ln]
    assert len(line) < 400 and '(1000000 characters)' in line, len(line)

    good = point_bytes(1.0, 2.0, 0.5)
    bad_points = [point_bytes(np.inf, 0, 0), point_bytes(1e308, 0, 0), point_bytes(30, 0, 0),
                  good[:20], bytes(range(7)) * 9]
    bad_masses = [0.0, -1.0, np.inf, np.nan, 1e7]
    for buf in bad_points:
        pubs['emitter'].publish(buf)
        ros.spin_for(0.02)
    for m in bad_masses:
        pubs['mass'].publish(Float64(data=m))
        ros.spin_for(0.02)
    fast = Vector3Stamped()
    fast.vector.x = 2e8
    pubs['ejection'].publish(fast)

    def counts():
        values = client.latest()[1]
        return {k: int(v) for k, v in values.items() if k.startswith('rejected_setpoints')}

    want = {'rejected_setpoints': 11, 'rejected_setpoints[setpoints/emitter]': 5,
            'rejected_setpoints[setpoints/mass]': 5, 'rejected_setpoints[setpoints/ejection]': 1}
    ros.spin_until(lambda: counts() == want, 20, f'the counts {want}')
    # One warning per topic per 5 s, the first with its reason (each reason: test_intake.py).
    first = [ln for ln in client.log().splitlines() if 'setpoints/emitter: refused' in ln]
    assert len(first) == 1 and 'is not finite' in first[0], first  # throttled: one per 5 s
    assert '[1 refused on setpoints/emitter since start, 1 since the last warning]' in first[0]
    ros.spin_for(5.2)
    pubs['emitter'].publish(point_bytes(1e308, 0, 0))
    ros.spin_until(lambda: '[6 refused on setpoints/emitter since start, 5 since the last '
                   'warning]' in client.log(), 10, 'the next warning with the count')
    # The particles still respawn at the last good emitter setpoint.
    pts = frames.wait(1)[0]
    reborn = pts[np.all(pts[:, 0] == pts[:, 1], axis=1), 0]
    assert len(reborn) and np.allclose(reborn, [1.0, 2.0, 0.5]), reborn[:3]


def test_values_that_cannot_work_are_refused_with_their_reason_and_stepping_goes_on(ros):
    """Through the parameter services, as ``ros2 param set`` sends them: more spheres than the
    cap, coordinates and velocities past their bounds, a 1 MB frame id; then at start-up."""
    from particle_sim.ros.simulator_params import MAX_OBSTACLES

    proc = sim(ros, 'particle_count:=100')
    client = NodeClient(ros, 'simulator', proc)
    frames = Frames(ros)
    frames.wait(2, timeout=30)

    def spheres(n):  # [x, y, z, radius] per sphere, on a 10 x 10 grid at z = 1
        return [float(x) for i in range(n) for x in (i % 10, i // 10 % 10, 1.0, 0.1)]

    res = client.set('obstacles', spheres(MAX_OBSTACLES + 1))
    assert not res.successful and f'{MAX_OBSTACLES + 1} spheres, more than the ' \
        f'{MAX_OBSTACLES}' in res.reason, res.reason
    refused = {'emitter_position': ([0.0, 1e300, 0.0], 'within 1e+09 m of the origin'),
               'attractor_position': ([2e9, 0.0, 0.0], 'within 1e+09 m of the origin'),
               'obstacles': ([0.0, 0.0, 1.0, 1e12], 'within 1e+09 m of the origin'),
               'wind': ([0.0, 0.0, 1e300], 'speed clip'),
               'ejection_velocity': ([5e8, 0.0, 0.0], 'speed clip'),
               'frame_id': ('f' * 1_000_000, 'at most 4096 characters (PATH_MAX), got 1000000')}
    for name, (value, why) in refused.items():
        before = client.get(name)
        res = client.set(name, value)
        assert not res.successful and why in res.reason, (name, res.reason[:300])
        assert len(res.reason) < 400 and client.get(name) == before, name
    client.set_ok('obstacles', spheres(MAX_OBSTACLES))
    assert len(client.get('obstacles')) == 4 * MAX_OBSTACLES
    (pts,) = frames.wait(1)
    assert len(pts) == 100 and np.isfinite(pts).all()
    assert proc.poll() is None

    res = subprocess.run([f'{BIN}/simulator', '--ros-args', '-p',
                          f'obstacles:={spheres(300)}'], env=ros.env(),
                         capture_output=True, text=True, timeout=60)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(err) == 1 and '300 spheres, more than the 256' in err[0], \
        res.stderr
