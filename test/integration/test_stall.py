"""A stopped reader costs the simulator nothing (issue 15): SIGSTOP one of two cloud readers.

The simulator publishes ``particles/cloud`` at 50k particles and 60 Hz to two reader processes
(``python -m benchmarks.stall probe``: the viewer's QoS and Fast DDS profile, every frame's
arrival time and stamp kept). One of them is stopped for 6 s. The floors are generous, half the
rate, for a loaded 2-core machine; ``python -m benchmarks.stall`` measures the real figures
(docs/PERFORMANCE.md). What is asserted:

- the simulator's step rate (its ``/diagnostics``) stays at half ``step_rate`` or more during
  the stop, and the other reader keeps half the rate;
- the stopped reader, once it goes on, gets frames again within a couple of seconds, and its
  first frame is a recent one (stamped at most a second before it arrives), not one queued
  while it was stopped, and at most its queue's two frames from the stop reach it at all.
"""

import json
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray

from conftest import REPO
from particle_sim.transport import qos

COUNT, RATE = 50_000, 60.0
STOP = 6.0  # [s]
FLOOR = RATE / 2  # [Hz]


def start_probe(ros, name):
    err = tempfile.TemporaryFile('w+')
    p = subprocess.Popen([sys.executable, '-m', 'benchmarks.stall', 'probe', '--name', name],
                         cwd=REPO, env=ros.env(), stdout=subprocess.PIPE, stderr=err, text=True,
                         start_new_session=True)
    p.err = err
    assert p.stdout.readline().strip() == 'ready', _err(p)
    return p


def _err(p):
    p.err.seek(0)
    return p.err.read()[-2000:]


def frames_of(p):
    """(N, 3): arrival monotonic [s], arrival wall [s], stamp [s] of every frame it took."""
    p.send_signal(signal.SIGCONT)
    p.terminate()
    out, _ = p.communicate(timeout=30)
    lines = [ln for ln in out.splitlines() if ln.startswith('{')]
    assert lines, _err(p)
    return np.array(json.loads(lines[-1])['frames']).reshape(-1, 3)


def rate(frames, start, end):
    t = frames[:, 0]
    return np.count_nonzero((t >= start) & (t < end)) / (end - start)


def test_a_stopped_reader_slows_neither_the_simulator_nor_the_other_reader(ros):
    steps = []  # (arrival, step_rate_hz, cloud subscribers)

    def on_diag(msg):
        for st in msg.status:
            if st.name.startswith('/simulator'):
                v = {kv.key: kv.value for kv in st.values}
                steps.append((time.monotonic(), float(v['step_rate_hz']),
                              int(v['cloud_subscribers'])))

    ros.node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.DIAGNOSTICS)
    ros.start('simulator', '--ros-args', '-p', f'particle_count:={COUNT}', '-p',
              f'step_rate:={RATE}')
    probes = []
    try:
        probes = [start_probe(ros, 'stall_probe_a'), start_probe(ros, 'stall_probe_b')]
        running, stopped = probes
        ros.spin_until(lambda: steps and steps[-1][2] >= 2, 60,
                       'the simulator to see both cloud readers')
        ros.spin_for(3.0)
        t_stop = time.monotonic()
        stopped.send_signal(signal.SIGSTOP)
        ros.spin_for(STOP)
        t_cont, w_cont = time.monotonic(), time.time()
        stopped.send_signal(signal.SIGCONT)
        ros.spin_for(3.0)
        a, b = frames_of(running), frames_of(stopped)
    finally:
        for p in probes:
            p.send_signal(signal.SIGCONT)
            p.kill()
            p.wait(10)

    during = [hz for t, hz, _ in steps if t_stop + 1.0 < t <= t_cont]
    print(f'\nstep rate during the stop: {during}; running reader '
          f'{rate(a, t_stop, t_cont):.1f} Hz before {rate(a, t_stop - 3, t_stop):.1f} Hz')
    assert len(during) >= 3, steps
    assert np.median(during) >= FLOOR, during
    assert rate(a, t_stop, t_cont) >= FLOOR
    before = b[b[:, 0] < t_stop]
    after = b[b[:, 0] >= t_cont]
    assert rate(before, t_stop - 3, t_stop) >= FLOOR  # it was a real reader
    assert len(after), 'the stopped reader got nothing after SIGCONT'
    first_delay, first_age = after[0, 0] - t_cont, after[0, 1] - after[0, 2]
    stale = int(np.count_nonzero(after[:, 2] < w_cont - 0.5))
    later = rate(after, t_cont + 1.0, t_cont + 3.0)
    print(f'resumed reader: first frame {first_delay:.3f} s after SIGCONT, {first_age:.3f} s '
          f'old; {stale} frames stamped while it was stopped; then {later:.1f} Hz')
    assert first_delay < 2.5
    assert first_age < 1.0, 'the first frame after the stop is an old one: a backlog'
    assert stale <= qos.CLOUD_READER.depth
    assert later >= FLOOR
