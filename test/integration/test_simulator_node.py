"""The simulator node as a process: segments, scene, diagnostics, parameters, setpoints, Euler."""

import math
import os
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

from conftest import REPO
from particle_sim.wire.markers import DELETEALL, LINE_LIST, decode_marker_array

PARAMS = os.path.join(REPO, 'config', 'params.yaml')
T = Parameter.Type


class Sim:
    """A simulator process plus the harness's subscriptions and parameter clients."""

    def __init__(self, ros, *overrides, params_file=True):
        args = ['--ros-args']
        if params_file:
            args += ['--params-file', PARAMS]
        for o in overrides:
            args += ['-p', o]
        self.ros = ros
        self.proc = ros.start('simulator', *args)
        node = ros.node
        self.frames = []
        self.scenes = []
        self.diags = []
        node.create_subscription(MarkerArray, 'particles/segments', self.frames.append,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                                 raw=True)
        node.create_subscription(
            MarkerArray, 'scene/markers', self.scenes.append,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL), raw=True)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.set_cli = node.create_client(SetParameters, '/simulator/set_parameters')
        self.atomic_cli = node.create_client(SetParametersAtomically,
                                             '/simulator/set_parameters_atomically')
        self.get_cli = node.create_client(GetParameters, '/simulator/get_parameters')
        ros.spin_until(lambda: self.frames, 30, 'the first particles/segments frame')

    def call(self, cli, req):
        self.ros.spin_until(cli.service_is_ready, 15, f'service {cli.srv_name}')
        fut = cli.call_async(req)
        self.ros.spin_until(fut.done, 10, f'reply from {cli.srv_name}')
        return fut.result()

    def set(self, *params):
        """Set parameters one by one; returns the SetParametersResult list."""
        req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        return self.call(self.set_cli, req).results

    def set_atomic(self, *params):
        req = SetParametersAtomically.Request(parameters=[p.to_parameter_msg() for p in params])
        return self.call(self.atomic_cli, req).result

    def get(self, name):
        res = self.call(self.get_cli, GetParameters.Request(names=[name]))
        value = parameter_value_to_python(res.values[0])
        return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') \
            else value

    def next_frames(self, k=1, timeout=10.0):
        """The next k frames published after now, decoded (arrays copied)."""
        start = len(self.frames)
        self.ros.spin_until(lambda: len(self.frames) >= start + k, timeout, f'{k} new frames')
        return [decode_marker_array(b) for b in self.frames[start:start + k]]

    def log(self):
        self.proc.log.seek(0)
        return self.proc.log.read()


def segments_of(frame):
    """(N, 2, 3) points of a decoded segments frame (all LINE_LIST markers, in id order)."""
    assert all(m.type == LINE_LIST and m.ns == 'segments' for m in frame)
    return np.concatenate([m.points for m in frame]).reshape(-1, 2, 3).copy()


def test_segments_scene_and_diagnostics(ros):
    sim = Sim(ros, 'particle_count:=500', 'step_rate:=30.0', 'backend:=numpy')
    raw = sim.frames[-1]
    msg = deserialize_message(raw, MarkerArray)  # rclpy's own decoder accepts our bytes
    (m,) = msg.markers
    assert m.type == Marker.LINE_LIST and m.action == Marker.ADD and m.ns == 'segments'
    assert m.header.frame_id == 'map' and m.scale.x == pytest.approx(0.02)
    assert len(m.points) == len(m.colors) == 2 * 500
    assert abs(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - time.time()) < 10.0
    (d,) = decode_marker_array(raw)
    assert [m.points[7].x, m.points[7].y, m.points[7].z] == d.points[7].tolist()
    assert [m.colors[3].r, m.colors[3].a] == pytest.approx([d.colors[3, 0], d.colors[3, 3]])
    tail, head = d.colors[0::2], d.colors[1::2]
    assert np.all(tail[:, 3] < head[:, 3]) and np.all(tail[:, :3] <= head[:, :3])

    # Particle order is stable: frame k+1 starts where frame k ended, particle by particle
    # (respawned particles excepted). Look among a few frames in case one was skipped.
    frames = [segments_of(f) for f in sim.next_frames(6)]
    chained = []
    for a, b in zip(frames, frames[1:]):
        same = np.all(b[:, 0] == a[:, 1], axis=1)
        respawned = np.all(b[:, 0] == b[:, 1], axis=1)
        chained.append(same.mean() > 0.9 and bool(np.all(same | respawned)))
    assert any(chained)

    ros.spin_until(lambda: sim.scenes, 10, 'scene/markers (transient local)')
    scene = decode_marker_array(sim.scenes[-1])
    assert scene[0].action == DELETEALL
    obstacles = [s for s in scene if s.ns == 'obstacles']
    assert [o.id for o in obstacles] == [0, 1, 2, 3]
    np.testing.assert_allclose(obstacles[1].position, [0.8, 1.0, 1.0])
    np.testing.assert_allclose(obstacles[1].scale, [0.9, 0.9, 0.9])
    (emitter,) = [s for s in scene if s.ns == 'emitter']
    np.testing.assert_allclose(emitter.position, [-3.0, 0.0, 0.3])
    (wind,) = [s for s in scene if s.ns == 'wind']
    np.testing.assert_allclose(wind.points[1] - wind.points[0], [0.4, 0.0, 0.0])

    def ours():
        for arr in sim.diags:
            for st in arr.status:
                if st.name.startswith('/simulator'):
                    return {kv.key: kv.value for kv in st.values}
        return None

    values = ros.spin_until(ours, 10, 'a /diagnostics status from the simulator')
    assert values['particle_count'] == '500' and values['backend'] == 'numpy'
    for key in ('step_rate_hz', 'step_ms', 'encode_ms', 'publish_ms', 'respawns_per_s',
                'dropped_steps'):
        assert math.isfinite(float(values[key])), key
    assert float(values['step_rate_hz']) > 0


BAD_VALUES = [
    (Parameter('dt', T.DOUBLE, 0.0), 'dt'),
    (Parameter('dt', T.DOUBLE, -0.01), 'dt'),
    (Parameter('dt', T.DOUBLE, float('nan')), 'dt'),
    (Parameter('k1', T.DOUBLE, float('inf')), 'k1'),
    (Parameter('wind', T.DOUBLE_ARRAY, [float('nan'), 0.0, 0.0]), 'finite'),
    (Parameter('restitution', T.DOUBLE, 1.5), 'restitution'),
    (Parameter('restitution', T.DOUBLE, -0.1), 'restitution'),
    (Parameter('k1', T.DOUBLE, -1.0), 'k1'),
    (Parameter('k2', T.DOUBLE, -0.5), 'k2'),
    (Parameter('wind', T.DOUBLE_ARRAY, [1.0, 2.0]), 'exactly 3'),
    (Parameter('obstacles', T.DOUBLE_ARRAY, [0.0, 0.0, 0.0]), '4 values per sphere'),
    (Parameter('obstacles', T.DOUBLE_ARRAY, [0.0, 0.0, 1.0, 0.0]), '> 0'),
    (Parameter('obstacles', T.DOUBLE_ARRAY, [0.0, 0.0, 1.0, 0.5, 1.0, 1.0, 1.0, -1.0]), '> 0'),
    (Parameter('obstacles', T.DOUBLE_ARRAY, [0.0, math.inf, 1.0, 0.5]), 'finite'),
    (Parameter('lifetime_range', T.INTEGER_ARRAY, [500, 100]), 'min <= max'),
    (Parameter('k1', T.STRING, 'strong'), 'Wrong parameter type'),
    (Parameter('obstacles', T.STRING_ARRAY, ['a', 'b', 'c', 'd']), 'Wrong parameter type'),
    (Parameter('particle_count', T.INTEGER, 0), 'particle_count'),
    (Parameter('particle_count', T.INTEGER, 10_000_001), 'particle_count'),
    (Parameter('collision_mode', T.STRING, 'bounce'), 'push_out'),
    (Parameter('collision_detection', T.STRING, 'psychic'), 'continuous'),
    (Parameter('color_mode', T.STRING, 'rainbow'), 'age'),
    (Parameter('seed', T.INTEGER, 5), 'read-only'),
]


def test_bad_values_are_rejected_and_good_ones_take_effect(ros):
    sim = Sim(ros, 'particle_count:=200', 'step_rate:=30.0', 'backend:=numpy')
    for param, why in BAD_VALUES:
        before = sim.get(param.name)
        (res,) = sim.set(param)
        assert not res.successful, f'{param.name}={param.value} was accepted'
        assert why in res.reason, f'{param.name}: unclear reason {res.reason!r}'
        after = sim.get(param.name)
        assert after == before, f'{param.name} changed after a rejected set'
    # An atomic set with one bad value is refused as a whole, and nothing changes.
    res = sim.set_atomic(Parameter('k1', T.DOUBLE, 2.0),
                         Parameter('obstacles', T.DOUBLE_ARRAY, [0.0, 0.0, 1.0, 0.0]))
    assert not res.successful and '> 0' in res.reason
    assert len(sim.get('obstacles')) == 16 and sim.get('k1') == 30.0
    # The node kept its state: still 200 particles, still stepping.
    assert segments_of(sim.next_frames(1)[0]).shape == (200, 2, 3)

    (r1, r2) = sim.set(Parameter('particle_count', T.INTEGER, 321),
                       Parameter('line_width', T.DOUBLE, 0.07))
    assert r1.successful and r2.successful, (r1.reason, r2.reason)
    ros.spin_until(lambda: len(decode_marker_array(sim.frames[-1])[0].points) == 642, 10,
                   'frames with 321 particles')
    (f,) = decode_marker_array(sim.frames[-1])
    assert f.scale[0] == pytest.approx(0.07)

    # Any number of spheres in one set; the scene shows the new ones.
    (res,) = sim.set(Parameter('obstacles', T.DOUBLE_ARRAY,
                               [1.0, 2.0, 3.0, 0.25, -1.0, -2.0, 0.5, 0.75]))
    assert res.successful, res.reason

    def two_spheres():
        if not sim.scenes:
            return None
        obs = [m for m in decode_marker_array(sim.scenes[-1]) if m.ns == 'obstacles']
        return obs if len(obs) == 2 else None

    obs = ros.spin_until(two_spheres, 10, 'scene/markers with the two new obstacles')
    np.testing.assert_allclose(obs[1].position, [-1.0, -2.0, 0.5])
    np.testing.assert_allclose(obs[1].scale, [1.5, 1.5, 1.5])


def respawn_points(frame):
    """Heads of the particles respawned in this frame (tail == head), (K, 3)."""
    seg = segments_of(frame)
    return seg[np.all(seg[:, 0] == seg[:, 1], axis=1), 1]


def test_setpoints_move_the_emitter_and_bad_ones_are_ignored(ros):
    sim = Sim(ros, 'particle_count:=300', 'step_rate:=30.0', 'backend:=numpy',
              'lifetime_range:=[2, 4]')
    pub = ros.node.create_publisher(PointStamped, 'setpoints/emitter', 10)
    mass_pub = ros.node.create_publisher(Float64, 'setpoints/mass', 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'setpoints/emitter match')
    ros.spin_until(lambda: mass_pub.get_subscription_count() > 0, 10, 'setpoints/mass match')
    target = np.array([4.0, -2.0, 1.25])
    sending = {'point': target}  # re-sent while waiting, so nothing hinges on one message

    def publish():
        if sending['point'] is not None:
            msg = PointStamped()
            msg.header.frame_id = 'map'
            msg.point.x, msg.point.y, msg.point.z = (float(c) for c in sending['point'])
            pub.publish(msg)

    def respawned_at(point):
        publish()
        pts = respawn_points(decode_marker_array(sim.frames[-1]))
        return len(pts) > 0 and np.all(pts == point)

    ros.spin_until(lambda: respawned_at(target), 10, 'respawns at the emitter setpoint')
    assert np.all(respawn_points(sim.next_frames(1)[0]) == target)

    # Non-finite points and non-positive masses are refused (with a warning).
    sending['point'] = [math.nan, 0.0, 0.0]
    mass_pub.publish(Float64(data=-1.0))
    for frame in sim.next_frames(6):
        publish()
        assert np.all(respawn_points(frame) == target)
    ros.spin_until(lambda: 'setpoints/emitter: refused: emitter (nan, 0, 0) is not finite'
                   in sim.log(), 10, 'the non-finite warning')
    ros.spin_until(lambda: 'setpoints/mass: refused: mass -1 kg is not in (0, 1e+06]'
                   in sim.log(), 10, 'the mass warning')

    # Setting the parameter afterwards takes over from the setpoint.
    sending['point'] = None
    (res,) = sim.set(Parameter('emitter_position', T.DOUBLE_ARRAY, [0.5, 0.5, 0.5]))
    assert res.successful, res.reason
    ros.spin_until(lambda: respawned_at(np.array([0.5, 0.5, 0.5])), 10,
                   'respawns at the new emitter_position parameter')


def euler_pairs(sim, count, timeout=15.0):
    """Pairs (A, B) of consecutive frames (B's tails are A's heads), at least ``count``."""
    pairs = []
    deadline = time.monotonic() + timeout
    while len(pairs) < count:
        a, b = (segments_of(f) for f in sim.next_frames(2))
        if np.array_equal(b[:, 0], a[:, 1]):
            pairs.append((a, b))
        assert time.monotonic() < deadline, 'no consecutive frames arrived'
    return pairs


def euler_residual(a, b, dt, k1, k2, wind, attractor, mass):
    """Max |v_{k+1} - v_k - dt a(p_k, v_k)| over particles, velocities from positions."""
    p0, p1, p2 = a[:, 0], a[:, 1], b[:, 1]
    v0, v1 = (p1 - p0) / dt, (p2 - p1) / dt
    d = attractor - p0
    r2 = np.einsum('ij,ij->i', d, d)
    acc = k1 * d / (r2 * np.sqrt(r2))[:, None] - k2 * (v0 - wind) / mass
    return np.max(np.abs(v1 - v0 - dt * acc)), np.max(np.abs(dt * acc))


def test_consecutive_frames_follow_the_euler_recurrence(ros):
    dt, attractor = 0.02, np.array([1.5, 0.0, 2.5])
    sim = Sim(ros, 'particle_count:=200', 'step_rate:=20.0', f'dt:={dt}', 'mass_spread:=0.0',
              'mass_mean:=2.0', 'ejection_spread:=0.0', 'capture_radius:=0.0',
              'far_distance:=1000000.0', 'lifetime_range:=[1000000, 1000000]',
              params_file=False)
    for a, b in euler_pairs(sim, 3):
        err, scale = euler_residual(a, b, dt, 6.0, 0.25, np.array([0.4, 0.0, 0.0]), attractor,
                                    2.0)
        assert scale > 1e-3 and err < 1e-7 * max(scale, 1.0), (err, scale)

    # A live change of k1 and wind shows up in the very recurrence the frames follow.
    (r1, r2) = sim.set(Parameter('k1', T.DOUBLE, 1.0),
                       Parameter('wind', T.DOUBLE_ARRAY, [0.0, 0.0, -3.0]))
    assert r1.successful and r2.successful
    sim.next_frames(2)
    for a, b in euler_pairs(sim, 2):
        new, scale = euler_residual(a, b, dt, 1.0, 0.25, np.array([0.0, 0.0, -3.0]),
                                    attractor, 2.0)
        old, _ = euler_residual(a, b, dt, 6.0, 0.25, np.array([0.4, 0.0, 0.0]), attractor, 2.0)
        assert new < 1e-7 * max(scale, 1.0) < old, (new, old)


def test_a_bad_start_up_value_exits_with_one_clear_line(ros):
    bad_range = ros.start('simulator', '--ros-args', '-p', 'restitution:=2.0')
    bad_range_order = ros.start('simulator', '--ros-args', '-p', 'lifetime_range:=[50, 10]')
    old_name = ros.start('simulator', '--ros-args', '-p', 'obstacle_radii:=[0.5]')
    bad_type = ros.start('simulator', '--ros-args', '-p', 'k1:=strong')
    for proc, words in ((bad_range, ('restitution', '2.0')),
                        (bad_range_order, ('lifetime_range must be [min, max] with min <= '
                                           'max, got [50, 10]',)),
                        (old_name, ('obstacle_radii was replaced by obstacles',)),
                        (bad_type, ('k1', 'strong'))):
        assert proc.wait(30) == 2
        proc.log.seek(0)
        lines = [x for x in proc.log.read().splitlines() if x.strip()]
        assert len(lines) == 1 and lines[0].startswith('simulator: error: '), lines
        assert all(w in lines[0] for w in words), lines


def test_paused_freezes_the_particles_and_keeps_publishing(ros):
    """`paused` stops stepping; the frozen frame keeps coming so viewers do not go stale."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from visualization_msgs.msg import MarkerArray

    from particle_sim.wire.markers import decode_marker_array

    frames = []
    ros.node.create_subscription(MarkerArray, 'particles/segments',
                                 lambda b: frames.append(decode_marker_array(b)[0].points.copy()),
                                 1, raw=True)
    ros.start('simulator', '--ros-args', '-p', 'particle_count:=50', '-p', 'step_rate:=30.0')
    ros.spin_until(lambda: len(frames) >= 2, 20, 'segments')
    client = AsyncParameterClient(ros.node, 'simulator')
    assert client.wait_for_services(10.0)
    fut = client.set_parameters([Parameter('paused', value=True)])
    ros.spin_until(fut.done, 10, 'set paused')
    assert fut.result().results[0].successful
    ros.spin_for(0.3)  # let in-flight frames drain
    n = len(frames)
    ros.spin_until(lambda: len(frames) >= n + 2, 5, 'frames while paused')
    assert np.array_equal(frames[-1], frames[-2])  # frozen
    fut = client.set_parameters([Parameter('paused', value=False)])
    ros.spin_until(fut.done, 10, 'set unpaused')
    n = len(frames)
    ros.spin_until(lambda: len(frames) >= n + 2, 5, 'frames after resuming')
    assert not np.array_equal(frames[-1], frames[-2])  # moving again


def test_ejection_setpoint_sets_the_velocity_of_new_particles(ros):
    dt = 0.02
    sim = Sim(ros, 'particle_count:=300', 'step_rate:=30.0', f'dt:={dt}', 'ejection_spread:=0.0',
              'lifetime_range:=[2, 4]', params_file=False)
    pub = ros.node.create_publisher(Vector3Stamped, 'setpoints/ejection', 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, 'setpoints/ejection match')
    target = np.array([0.5, -1.5, 4.0])
    msg = Vector3Stamped()
    msg.header.frame_id = 'map'
    msg.vector.x, msg.vector.y, msg.vector.z = (float(c) for c in target)
    emitter = np.array([-3.0, 0.0, 0.3])

    def first_step_velocities():
        pub.publish(msg)
        seg = segments_of(decode_marker_array(sim.frames[-1]))
        fresh = np.all(seg[:, 0] == emitter, axis=1) & np.any(seg[:, 1] != emitter, axis=1)
        return (seg[fresh, 1] - seg[fresh, 0]) / dt  # Euler moves x with the spawn velocity

    ros.spin_until(lambda: len(v := first_step_velocities()) > 5 and
                   np.allclose(v, target, atol=1e-9), 10, 'particles ejected at the setpoint')
