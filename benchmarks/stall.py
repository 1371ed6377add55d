"""A stalled reader costs the producer nothing (issue 15): SIGSTOP one reader for 10 s.

``python -m benchmarks.stall`` starts the ``simulator`` (100k particles, ``step_rate`` 60), a
headless ``viewer``, a ``recorder`` (its default topics: ``particles/cloud``) and a probe
reader (``particles/cloud`` with the viewer's QoS and profile, every frame's arrival and
stamp kept), then stops each reader in turn (``--targets``) for ``--stop`` seconds and lets it
go on again. ``--player`` also plays the recorded bag (``loop``) to two probes and stops one.
For each stop it prints, before / during / after, in the same run:

- the simulator's step rate (its ``/diagnostics``; the player: the other probe's rate);
- every other reader's rate: the viewer's frames received (its ``/diagnostics``), the frames
  in the bag by receive time, the probe's frames;
- the stopped reader on resume: how old the first frame it gets is (probe: the first frame's
  stamp against the wall clock on arrival; recorder: the first message written after the
  stop, receive time minus publish time; viewer: the stamp of its newest frame in the
  ``/diagnostics`` it sends after the stop), and how many frames from before the stop still
  reached it.

Goal: the simulator steps at >= 57 Hz throughout and the other readers keep >= 57 Hz.
``--smoke``: 2000 particles, a 1 s stop.
"""

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from benchmarks import rate as rate_bench
from benchmarks.common import add_domain, add_smoke, domains
from particle_sim.ros.processes import stop_processes
from particle_sim.transport.dds import config_path

TOPIC = 'particles/cloud'
BIN = os.path.dirname(sys.executable)


# --- the probe: a reader process that keeps every frame's arrival and stamp ------------------

def role_probe(args):
    """Subscribe to ``args.topic`` as the viewer does; on SIGTERM print one JSON line with
    [arrival monotonic, arrival wall, stamp] per frame."""
    rate_bench._setup_env('xml_reader')
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from particle_sim.transport import qos

    msgtype, stamp_of = rate_bench._stamp_decoder(args.topic)
    rclpy.init()
    node = rclpy.create_node(args.name)
    frames = []

    def on_msg(buf):
        sec, nsec = stamp_of(buf)
        frames.append((time.monotonic(), time.time(), sec + 1e-9 * nsec))

    node.create_subscription(msgtype, args.topic, on_msg, qos.CLOUD_READER, raw=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print('ready', flush=True)
    try:
        while not stop and rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
    except ExternalShutdownException:
        pass
    print(json.dumps({'frames': frames}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def probe(env, name, topic=TOPIC):
    p = subprocess.Popen([sys.executable, '-m', 'benchmarks.stall', 'probe', '--name', name,
                          '--topic', topic], env=env, stdout=subprocess.PIPE, text=True,
                         cwd=rate_bench.REPO)
    assert p.stdout.readline().strip() == 'ready'
    p.label = name
    return p


def probe_frames(p):
    p.send_signal(signal.SIGCONT)  # in case it is still stopped
    p.terminate()
    out, _ = p.communicate(timeout=30)
    return np.array(json.loads(out.strip().splitlines()[-1])['frames']).reshape(-1, 3)


# --- the measuring process: diagnostics, windows ---------------------------------------------

class Watch:
    """This process's own node: keeps every ``/diagnostics`` status with its arrival time."""

    def __init__(self):
        rate_bench._setup_env('xml_reader')
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        from particle_sim.transport import qos

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node('bench_stall_watch')
        self.status = []  # (monotonic, wall, name, {key: value})
        self.pids = [os.getpid()]  # our processes, for the CPU samples
        self.cpu = []  # (monotonic, machine busy [s], machine total [s], ours [s])
        self._next_cpu = 0.0
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      qos.DIAGNOSTICS)

    def _on_diag(self, msg):
        now, wall = time.monotonic(), time.time()
        for st in msg.status:
            self.status.append((now, wall, st.name, {kv.key: kv.value for kv in st.values}))

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=min(0.05, max(0.0, end -
                                                                      time.monotonic())))
            if time.monotonic() >= self._next_cpu:
                self._next_cpu = time.monotonic() + 0.5
                self.cpu.append((time.monotonic(), *cpu_sample(self.pids)))

    def cores(self, start, end):
        """(cores busy on the machine, cores ours) over [start, end], from the samples."""
        pts = [c for c in self.cpu if start - 0.3 <= c[0] <= end + 0.3]
        if len(pts) < 2:
            return float('nan'), float('nan')
        (t0, b0, _, o0), (t1, b1, _, o1) = pts[0], pts[-1]
        dt = max(t1 - t0, 1e-9)
        return (b1 - b0) / dt, (o1 - o0) / dt

    def spin_until(self, cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                last = {name: v for _, _, name, v in self.status}
                raise SystemExit(f'timed out waiting for {what}; last statuses: {last}')
            self.rclpy.spin_once(self.node, timeout_sec=0.05)

    def series(self, prefix, key):
        """[(monotonic, float value)] of ``key`` in the statuses whose name starts with
        ``prefix``."""
        return [(t, float(v[key])) for t, _, name, v in self.status
                if name.startswith(prefix) and key in v]

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def cpu_sample(pids):
    """(machine busy [core-s], machine total [core-s], ``pids``' CPU [s]) since boot."""
    tick = os.sysconf('SC_CLK_TCK')
    with open('/proc/stat') as f:
        f_ = [int(x) for x in f.readline().split()[1:]]
    total = sum(f_[:8]) / tick
    busy = total - (f_[3] + f_[4]) / tick  # minus idle and iowait
    ours = 0.0
    for pid in pids:
        try:
            with open(f'/proc/{pid}/stat') as f:
                st = f.read().rsplit(')', 1)[1].split()
            ours += (int(st[11]) + int(st[12])) / tick  # utime + stime
        except (OSError, IndexError, ValueError):
            pass
    return busy, total, ours


def stop_once(p, args, wait):
    """``args.span`` s running, ``args.stop`` s stopped, ``args.span`` s running again, with
    ``wait(seconds)`` in between; (stop, resume [monotonic s], resume [wall s])."""
    wait(args.span)
    t_stop = time.monotonic()
    p.send_signal(signal.SIGSTOP)
    wait(args.stop)
    t_cont, w_cont = time.monotonic(), time.time()
    p.send_signal(signal.SIGCONT)
    wait(args.span)
    return t_stop, t_cont, w_cont


def windows(t_stop, t_cont, span):
    """(label, start, end) of the three windows around one stop [monotonic s]."""
    return (('before', t_stop - span, t_stop), ('during', t_stop, t_cont),
            ('after', t_cont, t_cont + span))


def rate_in(times, start, end):
    """Events per second in [start, end)."""
    t = np.asarray(times)
    return float(np.count_nonzero((t >= start) & (t < end))) / max(end - start, 1e-9)


def diag_rate(series, start, end):
    """(median, min) of a per-window rate reported in /diagnostics, for reports that arrived
    in (start + 1, end] (each covers the second before it arrived)."""
    vals = [v for t, v in series if start + 1.0 < t <= end + 0.05]
    return (float(np.median(vals)), float(np.min(vals))) if vals else (float('nan'),) * 2


def counter_rate(series, start, end):
    """Per-second rate of a cumulative counter in /diagnostics over [start, end]."""
    pts = [(t, v) for t, v in series if start - 0.5 <= t <= end + 0.5]
    if len(pts) < 2:
        return float('nan')
    (t0, v0), (t1, v1) = pts[0], pts[-1]
    return (v1 - v0) / max(t1 - t0, 1e-9)


def bag_times(path):
    """(N, 2) receive and publish times [s, wall clock] of the particle frames in the bag
    directory ``path``."""
    from mcap.reader import make_reader

    out = []
    for name in sorted(os.listdir(path)):
        if name.endswith('.mcap'):
            with open(os.path.join(path, name), 'rb') as f:
                for _schema, channel, msg in make_reader(f).iter_messages():
                    if channel.topic.endswith(TOPIC):
                        out.append((msg.log_time, msg.publish_time))
    return np.array(out, np.float64).reshape(-1, 2) * 1e-9


# --- the simulator scenario ------------------------------------------------------------------

def simulator_scenario(args, env, tmp):
    """Simulator, viewer, recorder and probe; each target stopped in turn."""
    watch = Watch()
    procs, out = [], {}
    bag = os.path.join(tmp, 'bag')
    try:
        procs.append(subprocess.Popen(
            [os.path.join(BIN, 'simulator'), '--ros-args', '--params-file',
             config_path('params.yaml'), '-p', f'particle_count:={args.count}', '-p',
             f'step_rate:={args.rate}'], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        readers = {
            'viewer': subprocess.Popen(
                [os.path.join(BIN, 'viewer'), '--ros-args', '-p', 'headless:=true', '-p',
                 f'output_dir:={os.path.join(tmp, "frames")}', '-p', 'frame_interval:=0.5',
                 '-p', 'width:=320', '-p', 'height:=240'], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
            'recorder': subprocess.Popen(
                [os.path.join(BIN, 'recorder'), '--ros-args', '-p', f'output:={bag}'],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
            'probe': probe(env, 'bench_stall_probe'),
        }
        procs += readers.values()
        watch.pids += [p.pid for p in procs]
        watch.spin_until(lambda: _has(watch, '/simulator', 'cloud_subscribers', 3), 60,
                         'three cloud subscribers at the simulator')
        watch.spin_for(args.warmup)
        stops = []
        for target in args.targets:
            stops.append((target, *stop_once(readers[target], args, watch.spin_for)))
        probe_data = probe_frames(readers['probe'])
        readers['recorder'].send_signal(signal.SIGINT)
        readers['recorder'].wait(60)
        recorded = bag_times(bag)
        out = report_simulator(args, watch, stops, probe_data, recorded)
    finally:
        stop_processes(procs, 10.0, group=False)
        watch.close()
    return out


def _has(watch, prefix, key, at_least):
    s = watch.series(prefix, key)
    return bool(s) and s[-1][1] >= at_least


def report_simulator(args, watch, stops, probe_data, recorded):
    steps = watch.series('/simulator', 'step_rate_hz')
    viewer = watch.series('/viewer', 'frames_received')
    stamps = [(t, float(v['particles_stamp'])) for t, _, name, v in watch.status
              if name.startswith('/viewer') and v.get('particles_stamp')]
    result = []
    for target, t_stop, t_cont, w_cont in stops:
        print(f'{target} stopped for {t_cont - t_stop:.1f} s:', flush=True)
        row = {'target': target}
        for label, a, b in windows(t_stop, t_cont, args.span):
            med, lo = diag_rate(steps, a, b)
            busy, ours = watch.cores(a, b)
            send, _ = diag_rate(watch.series('/simulator', 'cloud_publish_ms'), a, b)
            lost = sum(v for t, v in watch.series('/simulator', 'cloud_superseded')
                       if a + 1.0 < t <= b + 0.05)
            parts = [f'simulator {med:5.1f} Hz (min {lo:4.1f}; cloud send {send:4.1f} ms, '
                     f'{lost:.0f} superseded)']
            rates = {'simulator': med, 'simulator_min': lo, 'others_cores': busy - ours}
            for name, hz in (('viewer', counter_rate(viewer, a, b)),
                             ('recorder', _bag_rate(recorded, a, b, t_cont, w_cont)),
                             ('probe', rate_in(probe_data[:, 0], a, b))):
                if name != target or label != 'during':
                    parts.append(f'{name} {hz:5.1f} Hz')
                    rates[name] = hz
            row[label] = rates
            print(f'  {label:6s}: ' + ', '.join(parts) + f'; cores busy {busy:.2f}, of them '
                  f'not this benchmark\'s {busy - ours:.2f}', flush=True)
        row['resume'] = resume(target, t_cont, w_cont, probe_data, recorded, stamps)
        print(f'  resumed: {row["resume"]["text"]}', flush=True)
        result.append(row)
    worst = min(r[w]['simulator_min'] for r in result for w in ('before', 'during', 'after'))
    others = min(v for r in result for k, v in r['during'].items()
                 if k not in ('simulator', 'simulator_min', 'others_cores'))
    print(f'worst simulator window {worst:.1f} Hz; slowest other reader during a stop '
          f'{others:.1f} Hz (goal >= 57 Hz each)', flush=True)
    return result


def _bag_rate(recorded, a, b, t_cont, w_cont):
    """Frames per second in the bag whose receive time falls in the monotonic window [a, b)
    (receive times are wall clock: shifted by the wall-monotonic offset at the resume)."""
    shift = w_cont - t_cont
    return rate_in(recorded[:, 0] - shift, a, b) if len(recorded) else 0.0


def resume(target, t_cont, w_cont, probe_data, recorded, stamps):
    """How fresh the stopped reader's first frames after the stop are."""
    if target == 'probe':
        after = probe_data[probe_data[:, 0] >= t_cont]
        if not len(after):
            return {'text': 'no frame after the stop', 'first_age_s': None}
        old = int(np.count_nonzero(after[:, 2] < w_cont - 0.1))
        age = after[0, 1] - after[0, 2]
        delay = after[0, 0] - t_cont
        fresh = after[after[:, 2] >= w_cont - 0.1]
        until = fresh[0, 0] - t_cont if len(fresh) else float('nan')
        return {'first_age_s': age, 'first_after_s': delay, 'stale_frames': old,
                'fresh_after_s': until,
                'text': f'first frame {delay * 1e3:.0f} ms after SIGCONT, {age * 1e3:.0f} ms '
                        f'old; {old} frames stamped while it was stopped; the first one '
                        f'stamped after it went on arrived {until * 1e3:.0f} ms after SIGCONT'}
    if target == 'recorder':
        after = recorded[recorded[:, 0] >= w_cont]
        if not len(after):
            return {'text': 'nothing recorded after the stop', 'first_age_s': None}
        old = int(np.count_nonzero(after[:, 1] < w_cont - 0.1))
        age = after[0, 0] - after[0, 1]
        return {'first_age_s': age, 'stale_frames': old,
                'text': f'first message received after the stop was {age * 1e3:.0f} ms old '
                        f'(receive - publish time); {old} messages published while it was '
                        'stopped were still recorded (its reliable queue of 10)'}
    seen = [(t, s) for t, s in stamps if t > t_cont + 0.3][:3]
    ages = [w_cont + (t - t_cont) - s for t, s in seen]
    return {'first_age_s': ages[0] if ages else None, 'ages_s': ages,
            'text': "newest frame's age in the viewer's first diagnostics after the stop: "
                    + ', '.join(f'{a * 1e3:.0f} ms' for a in ages)}


# --- the player scenario ---------------------------------------------------------------------

def player_scenario(args, env, bag):
    """The player loops ``bag``; two probes take it; one is stopped."""
    procs = []
    try:
        player = subprocess.Popen(
            [os.path.join(BIN, 'player'), bag, '--ros-args', '-p', 'loop:=true', '-p',
             'wait_for_subscribers:=2'], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        procs.append(player)
        a, b = probe(env, 'bench_stall_probe_a'), probe(env, 'bench_stall_probe_b')
        procs += [a, b]
        time.sleep(args.warmup)
        t_stop, t_cont, _ = stop_once(b, args, time.sleep)
        fa, fb = probe_frames(a), probe_frames(b)
    finally:
        stop_processes(procs, 10.0, group=False)
    print(f'player, probe b stopped for {t_cont - t_stop:.1f} s:', flush=True)
    rows = {}
    for label, s, e in windows(t_stop, t_cont, args.span):
        rows[label] = (rate_in(fa[:, 0], s, e), rate_in(fb[:, 0], s, e))
        print(f'  {label:6s}: probe a {rows[label][0]:5.1f} Hz' +
              ('' if label == 'during' else f', probe b {rows[label][1]:5.1f} Hz'), flush=True)
    after = fb[fb[:, 0] >= t_cont]
    if len(after):
        # The bag's stamps are old: compare with what probe a had just received.
        ahead = fa[fa[:, 0] <= after[0, 0]]
        lag = (ahead[-1, 2] - after[0, 2]) if len(ahead) else float('nan')
        print(f'  resumed: first frame {1e3 * (after[0, 0] - t_cont):.0f} ms after SIGCONT, '
              f'{1e3 * lag:.0f} ms of bag time behind the frame probe a had just received',
              flush=True)
    else:
        print('  resumed: no frame after the stop', flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='cmd')
    pr = sub.add_parser('probe')
    pr.add_argument('--name', default='bench_stall_probe')
    pr.add_argument('--topic', default=TOPIC)
    ap.add_argument('--count', type=int, default=100_000)
    ap.add_argument('--rate', type=float, default=60.0, help='step_rate [Hz]')
    ap.add_argument('--stop', type=float, default=10.0, help='how long a reader stays stopped')
    ap.add_argument('--span', type=float, default=5.0, help='window before and after [s]')
    ap.add_argument('--warmup', type=float, default=3.0)
    ap.add_argument('--targets', nargs='+', default=['viewer', 'recorder', 'probe'],
                    choices=['viewer', 'recorder', 'probe'])
    ap.add_argument('--player', action='store_true', help='also the player scenario')
    ap.add_argument('--dir', default=tempfile.gettempdir(), help='where the bag goes')
    add_domain(ap)
    add_smoke(ap, argv, count=2000, stop=1.0, span=2.0, warmup=1.0)
    args = ap.parse_args(argv)
    if args.cmd == 'probe':
        return role_probe(args)
    print(f'# stall benchmark: {args.count} particles at step_rate {args.rate:g}, each of '
          f'{args.targets} stopped for {args.stop:g} s; {os.cpu_count()} cores, load '
          f'{os.getloadavg()[0]:.1f}; {time.strftime("%Y-%m-%d %H:%M:%S %Z")}', flush=True)
    env = rate_bench._env(next(domains(args, 120 + os.getpid() % 20)))
    for name in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE'):  # this process's own node
        os.environ[name] = env[name]
    tmp = tempfile.mkdtemp(prefix='bench_stall_', dir=args.dir)
    try:
        simulator_scenario(args, env, tmp)
        if args.player:
            player_scenario(args, env, os.path.join(tmp, 'bag'))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
