"""The stepper thread carries out reset, step and burst requests, each with its own frame."""

import threading

import numpy as np
import pytest

from conftest import wait_for
from particle_sim.core.system import ParticleSystem
from particle_sim.ros.simulator_params import SPECS
from particle_sim.simulation.inputs import Inputs
from particle_sim.simulation.outputs import SegmentsOutput
from particle_sim.simulation.requests import Requests
from particle_sim.simulation.stepper import STOPPING, Stepper
from particle_sim.transport.frame_pipe import FramePipe
from particle_sim.wire import segment_frame
from particle_sim.wire.markers import decode_marker_array

EMITTER = [-3.0, 0.0, 0.3]


class Rig:
    """A stepper on a real frame pipe whose sender keeps a decoded copy of every frame."""

    def __init__(self, **overrides):
        values = {s.name: s.default for s in SPECS}
        values.update(particle_count=300, step_rate=50.0, backend='numpy', seed=3,
                      emitter_position=EMITTER, lifetime_range=[10**6, 10**6])
        values.update(overrides)
        self.values = values
        self.inputs = Inputs(values)
        self.system = ParticleSystem(values['particle_count'], self.inputs.base, seed=3,
                                     backend='numpy')
        self.frames = []
        self._lock = threading.Lock()
        self.pipe = FramePipe(self._send, segment_frame.reuse)
        self.errors = []
        self.stepper = Stepper(self.system, self.inputs, [SegmentsOutput(self.pipe, lambda: 1)],
                               stamp=lambda: (1, 2), publish_scene=lambda b: None,
                               log_error=self.errors.append)
        self.stepper.start()

    def _send(self, buffer):
        (m,) = decode_marker_array(buffer)
        with self._lock:
            self.frames.append(m.points.reshape(-1, 2, 3).copy())

    def count(self):
        with self._lock:
            return len(self.frames)

    def since(self, k):
        with self._lock:
            return self.frames[k:]

    def set(self, **changes):
        self.values.update(changes)
        self.inputs.set_parameters(self.values, changes)

    def call(self, kind, **args):
        return self.stepper.requests.submit(kind, **args).wait(5.0)

    def close(self):
        self.stepper.stop()
        self.pipe.stop()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()
    assert not r.errors, r.errors


def test_step_while_paused_publishes_exactly_one_stepped_frame(rig):
    rig.set(paused=True)
    wait_for(lambda: rig.count() >= 3, 5, what='frames')
    n = rig.count()
    wait_for(lambda: rig.count() >= n + 1, 5, what='a frozen republish')  # 2 Hz while paused
    frozen = rig.since(-1)[0]
    steps = rig.system.steps
    n = rig.count()
    ok, message = rig.call('step')
    assert ok, message
    assert f'now at step {steps + 1}' in message
    wait_for(lambda: rig.count() > n, 5, what='the stepped frame')  # queued before the reply
    new = rig.since(n)
    np.testing.assert_array_equal(new[0][:, 0], frozen[:, 1])  # one step on from the frozen one
    assert not np.array_equal(new[0][:, 1], frozen[:, 1])
    wait_for(lambda: rig.count() >= n + 3, 5, what='republishes of the new frame')
    assert all(np.array_equal(f, new[0]) for f in rig.since(n)), 'no further step'


def test_step_while_running_is_refused_and_stepping_goes_on(rig):
    ok, message = rig.call('step')
    assert not ok and 'paused' in message and 'running' in message
    n, steps = rig.count(), rig.system.steps
    wait_for(lambda: rig.system.steps >= steps + 3, 5, what='more steps')
    assert rig.count() > n


def test_reset_while_running_shows_every_particle_at_the_emitter(rig):
    wait_for(lambda: rig.system.steps >= 5, 5, what='a few steps')
    n = rig.count()
    ok, message = rig.call('reset', seed=3)
    assert ok and 'seed 3' in message and 'step 0' in message, message
    first = wait_for(lambda: [i for i, f in enumerate(rig.since(n))
                              if (f == np.array(EMITTER)).all()], 5, what='the reset frame')
    wait_for(lambda: len(rig.since(n)) > first[0] + 2, 5, what='steps after the reset')
    after = rig.since(n)[first[0] + 1:]
    np.testing.assert_array_equal(after[0][:, 0], np.broadcast_to(EMITTER, (300, 3)))
    assert rig.system.steps >= 1  # it runs on from step 0


def test_burst_and_its_refusals(rig):
    rig.set(paused=True)
    wait_for(lambda: rig.count() >= 2, 5, what='frames')
    n = rig.count()
    frozen = rig.since(-1)[0]
    ok, message = rig.call('burst', count=301, position=[0.0, 0.0, 1.0],
                           velocity=[0.0, 0.0, 1.0], spread=0.0)
    assert not ok and 'particle_count = 300' in message
    ok, message = rig.call('burst', count=10, position=[np.nan, 0.0, 1.0],
                           velocity=[0.0, 0.0, 1.0], spread=0.0)
    assert not ok and 'finite' in message
    assert all(np.array_equal(f, frozen) for f in rig.since(n)), 'a refusal changes nothing'
    n = rig.count()
    ok, message = rig.call('burst', count=40, position=[0.5, 0.5, 1.0],
                           velocity=[0.0, 0.0, 1.0], spread=0.0)
    assert ok and 'the 40 oldest' in message, message
    wait_for(lambda: rig.count() > n, 5, what='the burst frame')
    frame = rig.since(n)[0]
    at = (frame == np.array([0.5, 0.5, 1.0])).all(axis=(1, 2))
    assert at.sum() == 40


def test_requests_after_stop_are_refused():
    r = Rig()
    r.close()
    ok, message = r.call('reset', seed=1)
    assert not ok and message == STOPPING


def test_a_request_nobody_takes_is_cancelled_after_its_timeout():
    q = Requests()
    req = q.submit('reset', seed=1)
    assert q.wake.is_set()
    ok, message = req.wait(0.05)
    assert not ok and 'cancelled, nothing changed' in message
    assert q.take_all() == [], 'the stepper skips a cancelled request'
    req = q.submit('step')
    (taken,) = q.take_all()
    ok, message = req.wait(0.05)
    assert not ok and 'still carrying it out' in message
    taken.finish(True, 'late')  # the late outcome changes nothing for the caller
    q.close('closing')
    assert q.submit('step').wait(0.0) == (False, 'closing')
