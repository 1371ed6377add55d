"""The viewer's control layer against a live simulator process (no window needed)."""

import importlib.util

import pytest

if importlib.util.find_spec('particle_sim.nodes.simulator') is None:
    pytest.skip('particle_sim.nodes.simulator does not exist yet: nothing to control',
                allow_module_level=True)

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from particle_sim.viewer.controls import OBSTACLES, Controls  # noqa: E402


@pytest.fixture
def live(ros):
    sim = ros.start('simulator', '--ros-args', '-p', 'particle_count:=500',
                    '-p', 'step_rate:=20.0', '-p', 'obstacles:=[0.0, 0.0, 1.0, 0.5]')
    controls = Controls(ros.node, 'simulator', 'curve_animator')
    ros.spin_until(lambda: controls.sim.connected and 'obstacles' in controls.sim.values,
                   20.0, 'the controls to read the simulator parameters')
    assert sim.poll() is None, ros.logs()
    return controls


def finished(remote, key):
    st = remote.status.get(key)
    return st is not None and st.ok is not None


def check_slider_change_is_a_successful_parameter_set(ros, live):
    sim = live.sim
    assert sim.values['dt'] == pytest.approx(0.01666, abs=1e-4)
    sim.set('dt', 0.02)
    assert sim.get('dt') == 0.02, 'the slider shows the value while it is in flight'
    ros.spin_until(lambda: finished(sim, 'dt'), 10.0, 'the dt set to be answered')
    assert sim.status['dt'].ok is True, sim.status['dt'].reason
    # The simulator really has it: ask it directly, as `ros2 param get` would.
    client = AsyncParameterClient(ros.node, 'simulator')
    fut = client.get_parameters(['dt'])
    ros.spin_until(fut.done, 10.0, 'get_parameters')
    assert fut.result().values[0].double_value == pytest.approx(0.02)
    # An int from an integer-looking slider still lands as a double.
    sim.set('k1', 7)
    ros.spin_until(lambda: finished(sim, 'k1'), 10.0, 'the k1 set')
    assert sim.status['k1'].ok is True and sim.values['k1'] == 7.0


def check_bad_value_comes_back_with_its_reason_and_the_value_reverts(ros, live):
    sim = live.sim
    sim.set('restitution', 1.5)
    ros.spin_until(lambda: finished(sim, 'restitution'), 10.0, 'the restitution set')
    st = sim.status['restitution']
    assert st.ok is False
    assert 'restitution' in st.reason and '1' in st.reason, st.reason
    assert sim.get('restitution') == pytest.approx(0.6), 'the slider returns to the live value'
    live.set_wind_component(1, float('nan'))
    ros.spin_until(lambda: finished(sim, 'wind'), 10.0, 'the wind set')
    assert sim.status['wind'].ok is False and 'finite' in sim.status['wind'].reason


def check_obstacle_edits_are_sets_of_the_one_parameter(ros, live):
    sim = live.sim
    live.add_obstacle((1.0, 2.0, 1.5), 0.3)
    ros.spin_until(lambda: finished(sim, OBSTACLES), 10.0, 'the obstacle add')
    assert sim.status[OBSTACLES].ok is True, sim.status[OBSTACLES].reason
    centers, radii = live.obstacles()
    assert centers.tolist() == [[0.0, 0.0, 1.0], [1.0, 2.0, 1.5]] and radii.tolist() == [0.5, 0.3]
    live.resize_obstacle(0, -1.0)
    ros.spin_until(lambda: sim.status[OBSTACLES].ok is not None, 10.0, 'the bad resize')
    assert sim.status[OBSTACLES].ok is False and 'radi' in sim.status[OBSTACLES].reason
    assert live.obstacles()[1].tolist() == [0.5, 0.3], 'nothing changed'
    live.remove_obstacle(0)
    ros.spin_until(lambda: sim.status[OBSTACLES].ok is not None, 10.0, 'the remove')
    assert sim.status[OBSTACLES].ok is True
    assert live.obstacles()[0].tolist() == [[1.0, 2.0, 1.5]]
    # the simulator holds exactly that, in the one parameter
    client = AsyncParameterClient(ros.node, 'simulator')
    fut = client.get_parameters(['obstacles'])
    ros.spin_until(fut.done, 10.0, 'get_parameters')
    assert list(fut.result().values[0].double_array_value) == [1.0, 2.0, 1.5, 0.3]


def check_panel_follows_parameter_events_from_elsewhere(ros, live):
    other = AsyncParameterClient(ros.node, 'simulator')
    fut = other.set_parameters([Parameter('k2', value=0.9)])
    ros.spin_until(fut.done, 10.0, 'the outside set')
    assert fut.result().results[0].successful
    ros.spin_until(lambda: live.sim.values.get('k2') == 0.9, 10.0,
                   'the parameter event to reach the controls')


def check_coalescing_sends_only_the_newest_value(ros, live):
    sim = live.sim
    for v in (0.1, 0.2, 0.3, 0.4, 0.5):  # a dragged slider, faster than the answers
        sim.set('restitution', v)
    ros.spin_until(lambda: finished(sim, 'restitution') and not sim._pending, 10.0,
                   'the coalesced sets')
    ros.spin_until(lambda: sim.values.get('restitution') == 0.5, 10.0, 'the last value')
    assert sim.status['restitution'].ok is True


# One simulator per test keeps the suite fast (each start costs seconds of discovery).
def test_good_sets_succeed_coalesce_and_follow_outside_changes(ros, live):
    check_slider_change_is_a_successful_parameter_set(ros, live)
    check_coalescing_sends_only_the_newest_value(ros, live)
    check_panel_follows_parameter_events_from_elsewhere(ros, live)


def test_bad_values_and_obstacle_edits(ros, live):
    check_bad_value_comes_back_with_its_reason_and_the_value_reverts(ros, live)
    check_obstacle_edits_are_sets_of_the_one_parameter(ros, live)
    # The simulator either has a pause switch or the panel says it has none.
    assert 'paused' in live.sim.values or 'paused' in live.sim.missing


def test_service_buttons_call_the_services_and_show_their_answers(ros):
    import numpy as np
    from visualization_msgs.msg import MarkerArray

    from particle_sim.viewer.controls import TIMEOUT, RemoteTrigger
    from particle_sim.wire.markers import decode_marker_array

    frames = []
    ros.node.create_subscription(
        MarkerArray, 'particles/segments',
        lambda b: frames.append(decode_marker_array(b)[0].points.reshape(-1, 2, 3).copy()),
        10, raw=True)
    ros.start('simulator', '--ros-args', '-p', 'particle_count:=300', '-p', 'step_rate:=20.0',
              '-p', 'backend:=numpy', '-p', 'burst_count:=301')
    ros.start('curve_animator')
    c = Controls(ros.node, 'simulator', 'curve_animator')
    ready = lambda: c.sim.connected and all(  # noqa: E731
        t.client.service_is_ready() for t in c.services.values())
    ros.spin_until(ready, 20, 'the controls to see both nodes and their services')

    def answer(key):
        ros.spin_until(lambda: c.services[key].status.ok is not None, 10, f'the {key} answer')
        return c.services[key].status

    # Running: the step is refused, and the refusal's message is what the panel shows.
    assert not c.can_step
    assert c.step()
    assert not c.step(), 'one call at a time'
    st = answer('step')
    assert st.ok is False and 'paused' in st.reason, st.reason

    c.toggle_pause()
    ros.spin_until(lambda: c.can_step, 10, 'paused')
    ros.spin_for(0.3)
    n = len(frames)
    frozen = frames[-1]
    assert c.step()
    st = answer('step')
    assert st.ok is True and 'now at step' in st.reason, st.reason
    ros.spin_until(lambda: any(not np.array_equal(f, frozen) for f in frames[n:]), 10,
                   'the stepped frame')
    stepped = next(f for f in frames[n:] if not np.array_equal(f, frozen))
    kept = ~(stepped[:, 0] == stepped[:, 1]).all(axis=1)  # not respawned in this step
    assert kept.sum() > 250
    np.testing.assert_array_equal(stepped[kept, 0], frozen[kept, 1])

    assert c.reset()
    st = answer('reset')
    assert st.ok is True and 'step 0' in st.reason, st.reason
    # (the animator moves the emitter: every segment is zero-length at one point)
    ros.spin_until(lambda: (frames[-1] == frames[-1][0, 0]).all(), 10, 'the reset frame')

    assert c.burst()  # burst_count 301 > particle_count 300: refused with the reason
    st = answer('burst')
    assert st.ok is False and 'particle_count = 300' in st.reason, st.reason

    assert c.reset_curve()
    st = answer('curve_reset')
    assert st.ok is True and 't = 0' in st.reason, st.reason

    # No answer within TIMEOUT: the panel says so, and a late answer changes nothing.
    now = [0.0]
    late = RemoteTrigger(ros.node, '/simulator/step', clock=lambda: now[0])
    ros.spin_until(late.client.service_is_ready, 10, 'the step service')
    assert late.call()
    now[0] = TIMEOUT + 1.0
    late.poll()
    assert late.status.ok is False and 'no answer' in late.status.reason
    ros.spin_for(0.5)
    assert 'no answer' in late.status.reason and not late.busy
    missing = RemoteTrigger(ros.node, '/nobody/reset')
    assert not missing.call() and 'not available' in missing.status.reason
