"""The services through ROS from another process: simulator ~/reset, ~/step, ~/burst and the
curve animator's ~/reset, checked on the published bytes."""

import os

import numpy as np
from geometry_msgs.msg import PointStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger
from test_simulator_node import Sim, segments_of

from conftest import REPO
from curve_animator import curve_file
from particle_sim.core.forces import make_deriv
from particle_sim.core.integrate import euler_step
from particle_sim.core.sim_params import SimParams
from particle_sim.wire.markers import decode_marker_array
from particle_sim.wire.segment_frame import _STAMP_OFFSET

T = Parameter.Type
EMITTER = np.array([-3.0, 0.0, 0.3])  # the node's default emitter_position
STAMP = slice(_STAMP_OFFSET, _STAMP_OFFSET + 8)


class Services:
    """Trigger clients for a node's services, called as `ros2 service call` does."""

    def __init__(self, ros, node, names):
        self.ros = ros
        self.clients = {n: ros.node.create_client(Trigger, f'/{node}/{n}') for n in names}
        for n, cli in self.clients.items():
            # wait_for_service spins nothing; spin the harness while discovery runs
            ros.spin_until(lambda c=cli: c.wait_for_service(timeout_sec=0.05), 20,
                           f'service /{node}/{n}')

    def call(self, name):
        fut = self.clients[name].call_async(Trigger.Request())
        self.ros.spin_until(fut.done, 10, f'the answer of {name}')
        res = fut.result()
        return res.success, res.message


def without_stamp(raw):
    """A frame's bytes with header.stamp blanked (the only part a replay may change)."""
    b = bytearray(raw)
    b[STAMP] = bytes(8)
    return bytes(b)


def wait_frame(sim, start, predicate, what, timeout=10.0):
    """Index (into sim.frames) of the first frame from ``start`` on whose segments satisfy
    ``predicate``."""
    def find():
        for i in range(start, len(sim.frames)):
            if predicate(segments_of(sim.decoded(i))):
                return i + 1  # truthy even for index 0
        return None
    return sim.ros.spin_until(find, timeout, what) - 1


def segments(raw):
    """(N, 2, 3) points of raw segments frame bytes."""
    return segments_of(decode_marker_array(raw))


class FrameSim(Sim):
    """Sim with frames decoded on demand (cached)."""

    def __init__(self, *a, **kw):
        self._cache = {}
        super().__init__(*a, **kw)

    def decoded(self, i):
        if i not in self._cache:
            self._cache[i] = decode_marker_array(self.frames[i])
        return self._cache[i]

    def set_ok(self, *params):
        for r in self.set(*params):
            assert r.successful, r.reason

    def frozen(self):
        """Index of a frame once two frames in a row are the same (paused)."""
        def same():
            n = len(self.frames)
            return n >= 2 and np.array_equal(segments_of(self.decoded(n - 1)),
                                             segments_of(self.decoded(n - 2))) and n
        return self.ros.spin_until(same, 10, 'the frozen frame') - 1


def test_reset_shows_the_emitter_then_replays_the_same_frames(ros):
    sim = FrameSim(ros, 'particle_count:=400', 'step_rate:=30.0', 'backend:=numpy',
                   params_file=False)
    srv = Services(ros, 'simulator', ('reset', 'step'))
    at_emitter = lambda seg: bool((seg == EMITTER).all())  # noqa: E731
    assert not at_emitter(segments_of(sim.decoded(len(sim.frames) - 1)))

    # Running: the frame after the reset has every segment zero-length at the emitter, and
    # the steps go on from there (the next frame's tails are all at the emitter).
    start = len(sim.frames)
    ok, message = srv.call('reset')
    assert ok and 'seed 1' in message and 'step 0' in message, message
    i = wait_frame(sim, start, at_emitter, 'the reset frame')
    j = wait_frame(sim, i + 1, lambda seg: not at_emitter(seg), 'a step after the reset')
    after = segments_of(sim.decoded(j))
    assert (after[:, 0] == EMITTER).all()
    moved = (after[:, 1] != EMITTER).any(axis=1)
    assert moved.sum() > 300  # a few first lifetimes are 1 step: those respawned at once

    # Paused, the same seed and setpoints give the same frames, byte for byte (stamp aside).
    sim.set_ok(Parameter('paused', T.BOOL, True))
    sim.frozen()
    runs = []
    for _ in range(2):
        start = len(sim.frames)
        ok, message = srv.call('reset')
        assert ok, message
        r = wait_frame(sim, start, at_emitter, 'the reset frame while paused')
        frames = [sim.frames[r]]
        for _ in range(2):
            start = len(sim.frames)
            ok, message = srv.call('step')
            assert ok, message
            last = segments(frames[-1])
            k = wait_frame(sim, start, lambda seg, last=last: not np.array_equal(seg, last),
                           'the stepped frame')
            frames.append(sim.frames[k])
        runs.append([without_stamp(f) for f in frames])
    assert runs[0] == runs[1]
    first, second = (segments(f) for f in runs[0][1:])
    velocities = (first[:, 1] - first[:, 0]) / 0.01666
    assert velocities.std(axis=0).min() > 0.3  # drawn with the spread: the seed matters
    np.testing.assert_array_equal(second[:, 0], first[:, 1])


def reference_step(frame, p, mass):
    """The next frame after ``frame`` (N, 2, 3) by the numpy reference: the velocity before
    the frame's step from its two ends, that step's Euler velocity update, then one Euler
    step of state (p1, v1). Returns (next frame, |x1 - p1|), the latter a consistency check."""
    p0, p1 = frame[:, 0].T, frame[:, 1].T  # (3, N), as the core's forces take them
    m = np.full(p0.shape[1], mass)
    deriv = make_deriv(m, p)
    v0 = (p1 - p0) / p.dt
    x1, v1 = euler_step(deriv, (p0, v0), p.dt)
    x2, _ = euler_step(deriv, (p1, v1), p.dt)
    return np.stack([p1.T, x2.T], axis=1), float(np.abs(x1 - p1).max())


def test_step_is_one_euler_step_burst_takes_the_oldest_and_bad_requests_are_refused(ros):
    dt, mass, n = 0.02, 2.0, 300
    sim = FrameSim(ros, f'particle_count:={n}', 'step_rate:=20.0', 'backend:=numpy',
                   f'dt:={dt}', 'mass_spread:=0.0', f'mass_mean:={mass}', 'capture_radius:=0.0',
                   'far_distance:=1000000.0', 'lifetime_range:=[1000000, 1000000]',
                   params_file=False)
    ref = SimParams(dt=dt, k1=6.0, k2=0.25, wind=(0.4, 0.0, 0.0), attractor=(1.5, 0.0, 2.5),
                    mass_mean=mass, mass_spread=0.0)
    srv = Services(ros, 'simulator', ('step', 'burst'))
    sim.next_frames(10)  # every particle has lived 10 steps: older than any burst to come

    # Running: ~/step is refused with its reason, and the node keeps stepping.
    ok, message = srv.call('step')
    assert not ok and 'paused' in message and 'running' in message, message
    a, b = (segments_of(f) for f in sim.next_frames(2))
    assert not np.array_equal(a, b)

    sim.set_ok(Parameter('paused', T.BOOL, True))
    f0 = segments_of(sim.decoded(sim.frozen()))
    assert not (f0[:, 0] == f0[:, 1]).all(axis=1).any(), 'no respawn in the frozen frame'

    # A burst of 50 at P1: exactly those 50 segments become zero-length there, nobody else moves.
    p1, u1 = np.array([0.5, 0.5, 1.5]), np.array([0.0, 0.0, 2.0])
    sim.set_ok(Parameter('burst_count', T.INTEGER, 50),
               Parameter('burst_position', T.DOUBLE_ARRAY, p1.tolist()),
               Parameter('burst_velocity', T.DOUBLE_ARRAY, u1.tolist()),
               Parameter('burst_spread', T.DOUBLE, 0.3))
    start = len(sim.frames)
    ok, message = srv.call('burst')
    assert ok and 'the 50 oldest' in message, message
    at_p1 = lambda seg: (seg == p1).all(axis=(1, 2))  # noqa: E731
    i = wait_frame(sim, start, lambda seg: at_p1(seg).any(), 'the burst frame')
    f1 = segments_of(sim.decoded(i))
    first = at_p1(f1)
    assert first.sum() == 50
    np.testing.assert_array_equal(f1[~first], f0[~first])

    # ~/step: exactly one new frame, one numpy-reference Euler step from the previous frame
    # for every particle but the 50 burst ones (their velocity is not in the frame).
    start = len(sim.frames)
    ok, message = srv.call('step')
    assert ok and 'one step' in message, message
    k = wait_frame(sim, start, lambda seg: not np.array_equal(seg, f1), 'the stepped frame')
    f2 = segments_of(sim.decoded(k))
    excluded = (f1[:, 0] == f1[:, 1]).all(axis=1)
    assert excluded.sum() == 50 and np.array_equal(excluded, first)
    want, consistency = reference_step(f1[~excluded], ref, mass)
    assert consistency < 1e-9
    np.testing.assert_array_equal(f2[~excluded, 0], f1[~excluded, 1])
    np.testing.assert_allclose(f2[~excluded, 1], want[:, 1], rtol=0, atol=1e-9)
    assert np.abs(want[:, 1] - want[:, 0]).max() > 1e-3  # the step moved them
    np.testing.assert_array_equal(f2[first, 0], np.broadcast_to(p1, (50, 3)))
    burst_v = (f2[first, 1] - p1) / dt  # Euler moves x with the burst velocity
    np.testing.assert_allclose(burst_v.mean(axis=0), u1, atol=0.2)
    assert 0.15 < burst_v.std(axis=0).mean() < 0.45
    sim.ros.spin_for(1.2)  # two paused republishes
    assert all(np.array_equal(segments_of(sim.decoded(x)), f2)
               for x in range(k, len(sim.frames))), 'one step, not more'

    # A second burst of 270: the 250 that were not in the first are the oldest; 20 more come
    # from the first burst (then one step old).
    p2 = np.array([-0.5, 0.5, 1.0])
    sim.set_ok(Parameter('burst_count', T.INTEGER, 270),
               Parameter('burst_position', T.DOUBLE_ARRAY, p2.tolist()))
    start = len(sim.frames)
    ok, message = srv.call('burst')
    assert ok, message
    i = wait_frame(sim, start, lambda seg: (seg == p2).all(axis=(1, 2)).any(),
                   'the second burst frame')
    second = (segments_of(sim.decoded(i)) == p2).all(axis=(1, 2))
    assert second.sum() == 270 and second[~first].all() and second[first].sum() == 20

    # Bad requests: refused with a reason (by the parameter, or by ~/burst when it fires).
    for param, why in ((Parameter('burst_position', T.DOUBLE_ARRAY, [float('nan'), 0.0, 1.0]),
                        'finite'),
                       (Parameter('burst_velocity', T.DOUBLE_ARRAY, [0.0, float('inf'), 0.0]),
                        'finite'),
                       (Parameter('burst_spread', T.DOUBLE, -1.0), 'burst_spread'),
                       (Parameter('burst_count', T.INTEGER, 0), 'burst_count')):
        (res,) = sim.set(param)
        assert not res.successful and why in res.reason, (param.name, res.reason)
    before = len(sim.frames)
    sim.set_ok(Parameter('burst_count', T.INTEGER, n + 1))
    ok, message = srv.call('burst')
    assert not ok and f'particle_count = {n}' in message, message
    sim.set_ok(Parameter('burst_count', T.INTEGER, 10),
               Parameter('burst_position', T.DOUBLE_ARRAY, [2e6, 0.0, 0.0]))
    ok, message = srv.call('burst')
    assert not ok and 'scene bound' in message and 'far_distance' in message, message
    sim.ros.spin_for(0.6)
    assert all(np.array_equal(segments_of(sim.decoded(x)), segments_of(sim.decoded(i)))
               for x in range(before, len(sim.frames))), 'the refusals changed nothing'

    # ...and the node keeps stepping.
    sim.set_ok(Parameter('paused', T.BOOL, False))
    a, b = (segments_of(f) for f in sim.next_frames(2))
    assert not np.array_equal(a, b) and sim.proc.poll() is None
    ok, message = srv.call('step')
    assert not ok and 'paused' in message


def test_curve_animator_reset_goes_back_to_t_zero(ros):
    path = os.path.join(REPO, 'config', 'curves', 'orbit.txt')
    rows = curve_file.load(path).channels()['emitter']
    t0 = (rows[0] + rows[1]) / 2  # the curve starts at the midpoint of the first two sets
    got = []
    ros.node.create_subscription(PointStamped, 'setpoints/emitter',
                                 lambda m: got.append([m.point.x, m.point.y, m.point.z]), 50)
    ros.start('curve_animator', '--ros-args', '-p', f'curve_file:={path}',
              '-p', 't_increment:=0.01', '-p', 'rate:=50.0')
    srv = Services(ros, 'curve_animator', ('reset',))
    ros.spin_until(lambda: len(got) > 20, 20, 'setpoints')
    client = AsyncParameterClient(ros.node, 'curve_animator')
    fut = client.set_parameters([Parameter('paused', value=True)])
    ros.spin_until(fut.done, 10, 'set paused')
    ros.spin_for(0.3)
    held = got[-1]
    assert np.abs(np.array(held) - t0).max() > 0.1, 'paused away from the start'
    start = len(got)
    ok, message = srv.call('reset')
    assert ok and 't = 0' in message, message
    ros.spin_until(lambda: any(p != held for p in got[start:]), 10, 'the reset setpoint')
    new = [p for p in got[start:] if p != held]
    np.testing.assert_allclose(new[0], t0, rtol=0, atol=1e-12)  # the first one after it
    assert all(p == held for p in got[start:start + got[start:].index(new[0])])
    ros.spin_for(0.2)
    assert all(np.allclose(p, t0, atol=1e-12) for p in got[start + got[start:].index(new[0]):])
