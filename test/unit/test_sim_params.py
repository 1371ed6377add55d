"""The simulator's parameter table, without a node: checks, cross-checks, SimParams mapping."""

import os

import numpy as np
import yaml

from conftest import REPO
from particle_sim.ros.simulator_params import SPECS
from particle_sim.simulation.inputs import to_sim_params
from particle_sim.wire.scene_markers import scene_markers

BY_NAME = {s.name: s for s in SPECS}


def defaults():
    return {s.name: s.default for s in SPECS}


def test_params_yaml_covers_every_spec_and_passes_every_check():
    with open(os.path.join(REPO, 'config', 'params.yaml')) as f:
        section = yaml.safe_load(f)['/**/simulator']['ros__parameters']
    assert set(section) == set(BY_NAME)
    values = defaults() | section
    assert all(BY_NAME[k].check(v) is None for k, v in values.items())
    p = to_sim_params(values)
    assert p.obstacle_centers.shape == (4, 3) and p.obstacle_radii.tolist() == [
        0.55, 0.45, 0.4, 0.5]
    np.testing.assert_array_equal(p.obstacle_centers[1], [0.8, 1.0, 1.0])
    assert (p.lifetime_min, p.lifetime_max) == (120, 480)
    np.testing.assert_array_equal(p.emitter, [-3.0, 0.0, 0.3])
    assert p.collision_detection == 'continuous' and p.dt == 0.01666


def test_no_rule_spans_two_parameters_and_the_one_value_rules_name_the_problem():
    """Every single set (what ros2 param set / load send) is judged on its own."""
    assert BY_NAME['frame_id'].check('') == 'frame_id must not be empty'
    r = BY_NAME['lifetime_range']
    assert r.check([10, 5]) == 'lifetime_range must be [min, max] with min <= max, got [10, 5]'
    assert r.check([5, 10]) is None and r.check([7, 7]) is None
    assert r.check([0, 10]) == 'lifetime_range must be >= 1, got 0'
    assert r.check([5]) == 'lifetime_range must have exactly 2 values, got 1'
    o = BY_NAME['obstacles']
    assert o.check([]) is None and o.check([0.0, 0.0, 1.0, 0.5] * 7) is None
    assert o.check([0.0] * 5) == ('obstacles must hold 4 values per sphere (x, y, z, radius): '
                                  'got 5 values, 1 spheres and 1 left over')
    assert o.check([0, 0, 1, 0.5, 1, 1, 1, 0.0]) == (
        'obstacles: sphere 1 (values 4..7) has radius 0.0; it must be > 0')
    assert 'finite' in o.check([0, float('nan'), 1, 0.5])
    assert o.check([0.0, 0.0, 1.0, 0.5] * 256) is None
    assert o.check([0.0, 0.0, 1.0, 0.5] * 257) == (
        'obstacles: 257 spheres, more than the 256 the simulator takes (each sphere costs '
        'every particle a test per step)')


def test_every_coordinate_and_velocity_is_bounded_by_itself():
    for name in ('emitter_position', 'attractor_position', 'scene_center', 'burst_position'):
        spec = BY_NAME[name]
        assert spec.check([1e9, -1e9, 0.0]) is None, name
        reason = spec.check([0.0, 1e300, 0.0])
        assert reason.startswith(f'{name} must be <= 1000000000.0, got 1e+300: coordinates '
                                 'are within 1e+09 m of the origin'), reason
    for name in ('wind', 'ejection_velocity', 'burst_velocity'):
        spec = BY_NAME[name]
        assert spec.check([1e8, 0.0, -1e8]) is None, name
        assert 'speed clip' in spec.check([0.0, 0.0, -2e8]), name
    o = BY_NAME['obstacles']
    assert 'within 1e+09 m' in o.check([1e10, 0.0, 1.0, 0.5])
    assert 'within 1e+09 m' in o.check([0.0, 0.0, 1.0, 1e10])


def test_scene_markers_draw_what_the_parameters_say():
    ms = scene_markers([1, 2, 3], [4, 5, 6], [[0, 0, 1], [2, 2, 2]], [0.5, 0.25],
                       [0.0, 1.0, 0.0], 0.2, 'world', (3, 4), scene_center=(1, 1, 0))
    assert ms[0].action == 3 and [m.ns for m in ms[1:]] == [
        'obstacles', 'obstacles', 'emitter', 'attractor', 'wind']
    assert all(m.frame_id == 'world' and m.stamp_sec == 3 for m in ms)
    np.testing.assert_allclose(ms[2].scale, [0.5, 0.5, 0.5])
    np.testing.assert_allclose(ms[4].scale, [0.4, 0.4, 0.4])
    np.testing.assert_allclose(ms[5].points, [[1, 1, 4], [1, 2, 4]])
