"""The stepper never stays stuck: a new rate counts at once, slow rates keep frames coming,
and a failure on the hot path is logged once, counted, and recovered from on the next step."""

import time

import numpy as np
from test_stepper_requests import Rig

from conftest import wait_for


def stepped_frames(rig, since):
    """Frames after index ``since`` that show a step (tails differ from heads)."""
    return [f for f in rig.since(since) if not np.array_equal(f[:, 0], f[:, 1])]


def test_a_rate_set_back_from_0_1_hz_steps_within_one_new_period():
    rig = Rig(step_rate=60.0)
    try:
        wait_for(lambda: rig.count() > 5, 10, what='frames at 60 Hz')
        rig.set(step_rate=0.1)
        rig.stepper.wake()
        time.sleep(0.6)  # the pending wait is now ~10 s long
        steps = rig.system.steps
        rig.set(step_rate=60.0)
        t0 = time.monotonic()
        rig.stepper.wake()
        wait_for(lambda: rig.system.steps > steps, 5, interval=0.001, what='a step at 60 Hz')
        assert time.monotonic() - t0 < 0.1  # 1/60 s plus scheduling on a loaded machine
        wait_for(lambda: rig.system.steps >= steps + 30, 5, what='stepping at 60 Hz again')
    finally:
        rig.close()
    assert not rig.errors


def test_below_2_hz_the_frozen_frame_is_republished_twice_a_second():
    rig = Rig(step_rate=0.2)  # a step every 5 s
    try:
        wait_for(lambda: rig.count() >= 1, 10, what='the first frame')
        n, steps = rig.count(), rig.system.steps
        time.sleep(1.6)
        assert rig.count() - n >= 2, 'a viewer would say "no data"'
        assert rig.system.steps - steps <= 1
        level, message, _ = rig.stepper.report()
        assert level == 'ok', message  # 0 or 1 steps in a 1 s window is on target at 0.2 Hz
    finally:
        rig.close()
    assert not rig.errors


def test_a_failing_step_is_logged_once_counted_and_stepping_recovers():
    rig = Rig()
    infos = []
    rig.stepper.failures.info = infos.append
    real = rig.system.step
    fail = {'left': 5}

    def flaky(*a, **k):
        if fail['left'] > 0:
            fail['left'] -= 1
            raise RuntimeError('encode failed')
        return real(*a, **k)

    try:
        wait_for(lambda: rig.count() > 2, 10, what='frames')
        rig.stepper.report()
        rig.system.step = flaky
        wait_for(lambda: fail['left'] == 0, 5, what='the failures')
        n = rig.count()
        wait_for(lambda: len(stepped_frames(rig, n)) >= 3, 5, what='steps after the failures')
        level, message, values = rig.stepper.report()
        values = dict(values)
        assert values['failures'] == 5 and values['failures_total'] == 5
        assert level != 'error' and 'failing' not in message  # recovered: nothing fails now
    finally:
        rig.close()
    assert len(rig.errors) == 1 and 'step failed' in rig.errors[0], rig.errors
    assert infos == ['step works again after 5 failures']


def test_a_resize_that_runs_out_of_memory_keeps_the_particles_and_says_so_once():
    rig = Rig()
    real = rig.system.resize

    def no_memory(n):
        if n > 10_000:
            raise MemoryError(f'cannot allocate {n} particles')
        return real(n)

    rig.system.resize = no_memory
    try:
        wait_for(lambda: rig.count() > 2, 10, what='frames')
        rig.set(particle_count=50_000)
        n = rig.count()
        wait_for(lambda: len(stepped_frames(rig, n)) >= 5, 5, what='steps after the resize')
        wait_for(lambda: rig.stepper.failures.total >= 5, 5, what='a try on every step')
        assert all(len(f) == 300 for f in rig.since(n))
        level, message, values = rig.stepper.report()
        values = dict(values)
        assert level == 'error' and 'resizing the particle pool' in message
        assert values['particle_count'] == 300 and values['particle_count_requested'] == 50_000
        assert values['failures'] >= 5  # tried again on every step, counted, logged once
        rig.set(particle_count=300)  # what the pool holds: nothing fails any more
        wait_for(lambda: len(rig.errors) == 2, 5, what='the recovery line')
        rig.stepper.report()
        time.sleep(0.2)
        assert rig.stepper.report().level != 'error'
        rig.set(particle_count=2000)  # a count that fits: the pool follows again
        wait_for(lambda: len(rig.since(-1)[0]) == 2000, 5, what='frames of 2000')
        assert rig.stepper.report().level != 'error'
    finally:
        rig.close()
    # (the Rig logs info lines as errors too): one report of the failure, one of the recovery
    assert len(rig.errors) == 2 and '50000 particles' in rig.errors[0], rig.errors
    assert rig.errors[1].startswith('resizing the particle pool works again after '), rig.errors
