"""The setpoint rule: finite, within the scene bound, mass in (0, 1e6]; refusals counted."""

import numpy as np
import pytest

from fixtures.setpoint_bytes import mass_bytes as mass
from fixtures.setpoint_bytes import point_bytes as point
from particle_sim.ros.simulator_params import SPECS
from particle_sim.simulation.inputs import Inputs
from particle_sim.simulation.intake import Intake


@pytest.fixture
def intake():
    values = {s.name: s.default for s in SPECS}  # scene_center 0, far_distance 25 m
    warnings = []
    i = Intake(Inputs(values), warnings.append)
    i.warnings = warnings
    return i


@pytest.mark.parametrize('key, buf, reason', [
    ('emitter', point(np.inf, 0, 0), 'emitter (inf, 0, 0) is not finite'),
    ('emitter', point(np.nan, 0, 0), 'emitter (nan, 0, 0) is not finite'),
    ('attractor', point(1e308, 0, 0), 'attractor (1e+308, 0, 0) is 1e+308 m from scene_center'),
    ('attractor', point(0, 0, 25.001), 'beyond the scene bound far_distance = 25 m'),
    ('ejection', point(0, -2e8, 0), 'ejection (0, -2e+08, 0) is 2e+08 m/s, faster than 1e+08'),
    ('mass', mass(0.0), 'mass 0 kg is not in (0, 1e+06]'),
    ('mass', mass(-1.0), 'mass -1 kg is not in'),
    ('mass', mass(np.inf), 'mass inf kg is not in'),
    ('mass', mass(1e308), 'mass 1e+308 kg is not in'),
    ('emitter', point(1, 2, 3)[:30], 'refused 30 bytes: truncated PointStamped'),
    ('mass', b'\x00\x01\x00\x00\x01', 'refused 5 bytes: truncated setpoint'),
    ('emitter', b'\x01\x00\x00\x00' + bytes(40), 'unsupported CDR encapsulation'),
    ('emitter', bytes(range(60)), 'unsupported CDR encapsulation'),
])
def test_what_breaks_the_rule_is_refused_with_its_reason(intake, key, buf, reason):
    assert not intake.take(key, buf)
    assert len(intake.warnings) == 1 and reason in intake.warnings[0], intake.warnings
    assert intake.rejections.counts() == {f'setpoints/{key}': 1}
    assert intake.inputs.take()[0].emitter.tolist() == [-3.0, 0.0, 0.3]  # nothing applied


def test_good_setpoints_are_applied_and_the_bound_is_inclusive(intake):
    assert intake.take('emitter', point(0, 0, 25.0))
    assert intake.take('mass', mass(1e6))
    params, _ = intake.inputs.take()
    assert params.emitter.tolist() == [0, 0, 25.0] and params.mass_mean == 1e6
    assert intake.report() == [('rejected_setpoints', 0)]


def test_counts_per_topic_survive_the_throttle(intake):
    for _ in range(7):
        intake.take('emitter', point(99, 0, 0))
    intake.take('mass', mass(-2))
    assert len(intake.warnings) == 2  # one per topic in 5 s
    assert intake.report() == [('rejected_setpoints', 8),
                               ('rejected_setpoints[setpoints/emitter]', 7),
                               ('rejected_setpoints[setpoints/mass]', 1)]


def test_a_foreign_frame_is_taken_and_warned_about_cut_short(intake):
    assert intake.take('emitter', point(1, 1, 1, 'x' * 100_000))
    (w,) = intake.warnings
    assert "taken as 'map'" in w and len(w) < 250 and '(100000 characters)' in w
