"""The stepper's particle topics: each built only while it has subscribers, both from the same
step, and a failure on the hot path (allocation, encoding, publishing) logged once, counted,
and recovered from on the next step, without leaking the frame pool (issue 14, class 2)."""

import threading

import numpy as np
import pytest

from conftest import wait_for
from particle_sim.core.backend import numba_available
from particle_sim.core.system import ParticleSystem
from particle_sim.ros.simulator_params import SPECS
from particle_sim.simulation import outputs as outputs_module
from particle_sim.simulation import stepper as stepper_module
from particle_sim.simulation.outputs import CloudOutput, SegmentsOutput
from particle_sim.simulation.stepper import Stepper
from particle_sim.transport.frame_pipe import FramePipe
from particle_sim.wire import cloud, segment_frame
from particle_sim.wire.markers import decode_marker_array


class Rig:
    """A stepper with both topics on real frame pipes; subscriber counts are set by the test,
    and each sender keeps what it was sent."""

    def __init__(self, count=2000, fail_send=None, **overrides):
        values = {s.name: s.default for s in SPECS}
        values.update(particle_count=count, step_rate=100.0, backend='numpy', seed=3)
        values.update(overrides)
        self.values = values
        from particle_sim.simulation.inputs import Inputs

        self.inputs = Inputs(values)
        self.system = ParticleSystem(count, self.inputs.base, seed=3, backend='numpy')
        self.subs = {'segments': 1, 'cloud': 1}
        self.sent = {'segments': [], 'cloud': []}
        self.fail_send = fail_send or {}
        self._lock = threading.Lock()
        self.errors, self.infos = [], []
        self.pipes = {k: FramePipe(lambda buf, k=k: self._send(k, buf), make)
                      for k, make in (('segments', segment_frame.reuse),
                                      ('cloud', cloud.reuse))}
        self.stepper = Stepper(
            self.system, self.inputs,
            [SegmentsOutput(self.pipes['segments'], lambda: self.subs['segments']),
             CloudOutput(self.pipes['cloud'], lambda: self.subs['cloud'])],
            stamp=lambda: (1, 2), publish_scene=lambda b: None, log_error=self.errors.append,
            log_info=self.infos.append)
        for k, pipe in self.pipes.items():  # as the node wires them
            pipe._on_error = lambda e, k=k: self.stepper.failures.failed(
                f'particles/{k} publish', repr(e))
            pipe._on_sent = lambda k=k: self.stepper.failures.ok(f'particles/{k} publish')

    def _send(self, kind, buf):
        if self.fail_send.get(kind):
            self.fail_send[kind] -= 1
            raise RuntimeError(f'{kind} publish refused')
        with self._lock:
            self.sent[kind].append(bytes(buf))

    def count(self, kind):
        with self._lock:
            return len(self.sent[kind])

    def last(self, kind):
        with self._lock:
            return self.sent[kind][-1]

    def set(self, **changes):
        self.values.update(changes)
        self.inputs.set_parameters(self.values, changes)

    def report(self):
        return dict(self.stepper.report().values)

    def start(self):
        self.stepper.start()
        return self

    def close(self):
        self.stepper.stop()
        for pipe in self.pipes.values():
            pipe.stop()


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_no_encode_happens_for_a_topic_nobody_subscribes(rig, monkeypatch):
    calls = {'cloud': 0, 'colors': 0, 'paint': 0}
    real_encode, real_rows = outputs_module.encode_points, stepper_module.color_rows
    real_paint = outputs_module.paint_points

    def counting_encode(*a, **k):
        calls['cloud'] += 1
        return real_encode(*a, **k)

    def counting_paint(*a, **k):
        calls['paint'] += 1
        return real_paint(*a, **k)

    def counting_rows(*a, **k):
        calls['colors'] += 1
        return real_rows(*a, **k)

    monkeypatch.setattr(outputs_module, 'encode_points', counting_encode)
    monkeypatch.setattr(outputs_module, 'paint_points', counting_paint)
    monkeypatch.setattr(stepper_module, 'color_rows', counting_rows)
    acquired = {'segments': 0, 'cloud': 0}
    for kind, pipe in rig.pipes.items():
        real = pipe.acquire
        pipe.acquire = lambda *a, real=real, kind=kind: (
            acquired.__setitem__(kind, acquired[kind] + 1), real(*a))[1]

    rig.subs.update(segments=0, cloud=0)
    rig.start()
    wait_for(lambda: rig.system.steps >= 30, 10, what='steps with nobody listening')
    assert calls == {'cloud': 0, 'colors': 0, 'paint': 0}
    assert acquired == {'segments': 0, 'cloud': 0}
    assert rig.count('segments') == rig.count('cloud') == 0

    rig.subs['segments'] = 1  # segments only: the cloud still costs nothing
    wait_for(lambda: rig.count('segments') >= 10, 10, what='segments frames')
    assert calls['cloud'] == calls['paint'] == 0 and acquired['cloud'] == 0
    assert calls['colors'] > 0

    rig.subs.update(segments=0, cloud=1)  # cloud only: the step writes points and colours
    n, before = rig.count('segments'), dict(calls)
    wait_for(lambda: rig.count('cloud') >= 10, 10, what='cloud frames')
    # no encode from segments, no colour rows, no separate paint (one step may straddle)
    assert all(calls[k] <= before[k] + 1 for k in calls), (before, calls)
    seg_calls = acquired['segments']
    wait_for(lambda: rig.count('cloud') >= 20, 10, what='more cloud frames')
    assert acquired['segments'] == seg_calls and rig.count('segments') <= n + 1
    assert not rig.errors, rig.errors


BACKENDS = ['numpy'] + (['numba'] if numba_available() else [])


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_cloud_stepped_in_place_is_republished_unchanged_when_paused(backend):
    """Cloud only: the step writes the frame's points itself. Paused, the frozen frame is
    encoded again from the segments rebuilt out of those points: the same bytes but the
    stamp, and the same points the state gives."""
    r = Rig()
    r.system.set_backend(backend)
    r.subs.update(segments=0, cloud=1)
    try:
        r.start()
        wait_for(lambda: r.count('cloud') >= 5, 10, what='cloud frames')
        r.set(paused=True)
        paused_at = r.count('cloud')
        # two republished frames later the last stepped frame has long gone out
        wait_for(lambda: r.count('cloud') >= paused_at + 2, 10, what='frames after the pause')
        steps = r.system.steps
        n = r.count('cloud')
        wait_for(lambda: r.count('cloud') >= n + 2, 10, what='republished frozen frames')
        assert r.system.steps == steps
        with r._lock:
            frames = r.sent['cloud'][n - 1:]
    finally:
        r.close()
    data = [cloud.decode_cloud(f).data.tobytes() for f in frames]
    assert all(d == data[0] for d in data[1:]), 'a republished frame differs from the last step'
    c = cloud.decode_cloud(frames[-1])
    heads = np.column_stack([cloud.field(c, k) for k in 'xyz'])
    np.testing.assert_array_equal(heads, r.system.x.astype(np.float32))
    assert not r.errors, r.errors


def test_both_topics_show_the_same_step(rig):
    rig.set(paused=True)  # a frozen state: both topics republish the same step
    rig.start()
    wait_for(lambda: rig.count('segments') >= 2 and rig.count('cloud') >= 2, 10, what='frames')
    (m,) = decode_marker_array(rig.last('segments'))
    c = cloud.decode_cloud(rig.last('cloud'))
    assert (c.stamp_sec, c.stamp_nanosec) == (m.stamp_sec, m.stamp_nanosec) == (1, 2)
    assert c.frame_id == m.frame_id == 'map' and c.width == len(m.points) // 2 == 2000
    heads = m.points.reshape(-1, 2, 3)[:, 1]
    np.testing.assert_array_equal(
        np.column_stack([cloud.field(c, k) for k in 'xyz']), heads.astype(np.float32))


def test_a_frame_that_cannot_be_allocated_once_does_not_leak_the_pool(rig, monkeypatch):
    """Issue 14: the segment frame raises MemoryError for large counts; 20k -> 100k -> 2k
    particles with subscribers. Stepping and publishing carry on at 2k, the failure is logged
    once, counted in the diagnostics, and its recovery is noted; the cloud was never hurt."""
    real = segment_frame.SegmentFrame.__init__

    def fragile(self, n, *a, **k):
        if n > 50_000:
            raise MemoryError(f'cannot allocate a frame for {n} particles')
        real(self, n, *a, **k)

    monkeypatch.setattr(segment_frame.SegmentFrame, '__init__', fragile)
    rig.set(particle_count=20_000)
    rig.start()
    wait_for(lambda: rig.count('segments') >= 3, 20, what='frames at 20k')
    rig.set(particle_count=100_000)
    wait_for(lambda: rig.stepper.failures.count('particles/segments alloc') >= 5,
             20, what='failed allocations at 100k')
    at_100k = rig.count('cloud')
    wait_for(lambda: rig.count('cloud') > at_100k + 3, 20, what='cloud frames at 100k')
    assert cloud.decode_cloud(rig.last('cloud')).width == 100_000
    values = rig.report()
    assert values['segments_alloc_failures'] >= 5 and values['cloud_alloc_failures'] == 0
    failing = rig.stepper.report()
    assert failing.level == 'error' and 'particles/segments alloc (' in failing.message
    rig.set(particle_count=2000)
    n = rig.count('segments')
    wait_for(lambda: rig.count('segments') >= n + 5, 20, what='segments frames at 2k again')
    (m,) = decode_marker_array(rig.last('segments'))
    assert len(m.points) == 4000
    alloc_errors = [e for e in rig.errors if 'alloc failed' in e]
    assert len(alloc_errors) == 1 and 'MemoryError' in alloc_errors[0], rig.errors
    assert any('particles/segments alloc works again after' in i for i in rig.infos)
    assert rig.report()['segments_alloc_failures'] >= 5  # totals stay


def test_encode_and_publish_failures_are_counted_and_recovered_per_topic(monkeypatch):
    r = Rig(fail_send={'segments': 4})
    real = outputs_module.encode_points
    left = {'n': 3}

    def flaky(*a, **k):
        if left['n']:
            left['n'] -= 1
            raise ValueError('bad encode')
        return real(*a, **k)

    monkeypatch.setattr(outputs_module, 'encode_points', flaky)
    try:
        r.start()
        wait_for(lambda: r.count('segments') >= 5 and r.count('cloud') >= 5, 20,
                 what='both topics recovering')
        values = r.report()
        assert values['cloud_encode_failures'] == 3 and values['segments_encode_failures'] == 0
        assert values['segments_publish_failures'] == 4 and values['cloud_publish_failures'] == 0
        assert [e for e in r.errors if 'encode failed' in e] == [
            "particles/cloud encode failed: ValueError('bad encode') (logged once; repeats are "
            'counted in /diagnostics until it works again)']
        assert len([e for e in r.errors if 'publish failed' in e]) == 1
        assert 'particles/cloud encode works again after 3 failures' in r.infos
        assert 'particles/segments publish works again after 4 failures' in r.infos
        assert values['failures_total'] == 7
    finally:
        r.close()
