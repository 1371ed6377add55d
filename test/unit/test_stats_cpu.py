"""The simulator's status carries the process's CPU time per step (all threads), the figure
that says what a step costs whatever else the machine runs."""

import time

from particle_sim.simulation import stats


def burn(seconds):
    """Spin this thread for ``seconds`` of its own CPU time."""
    end = time.thread_time() + seconds
    while time.thread_time() < end:
        pass


def test_cpu_per_step_and_percent_are_the_processs_cpu_time_over_the_window():
    w = stats.Window()
    burn(0.2)
    w.steps = 4
    time.sleep(0.2)  # wall time without CPU: the percentage halves, the per-step time does not
    r = stats.report(w, time.monotonic(), target=60.0, topics=[], count=10, backend='numpy',
                     dropped_total=0, steps_total=4)
    values = dict(r.values)
    per_step, percent = float(values['cpu_ms_per_step']), float(values['cpu_percent'])
    assert 48.0 <= per_step <= 60.0, per_step  # 200 ms of CPU over 4 steps
    elapsed = time.monotonic() - w.t0
    assert abs(percent - 100.0 * 0.2 / elapsed) <= 15.0, (percent, elapsed)
    assert 30.0 <= percent <= 65.0
