"""``particles/cloud`` against ``particles/segments``, side by side in one run (issue 13).

Each sub-command prints both topics and their ratio (cloud / segments):

- ``local``: the ``simulator`` at 100k, 300k and 1M particles, ``step_rate`` 60; a subscriber
  in another process takes one topic at a time (so the simulator builds only that one) with
  the viewer's QoS and decodes every frame. Received Hz, and the simulator's step rate.
- ``hosts``: the same across two network namespaces joined by a veth shaped with ``tc ...
  tbf`` on both ends (root only; 192.0.2.0/24; benchmarks/hosts.py): Hz at 100k over 1 Gbit/s,
  and over 100 Mbit/s the particle count that still reaches 30 Hz (interpolated between
  measured counts).
- ``deserialize``: ``rclpy.serialization.deserialize_message`` of one 100k frame of each
  (what ``ros2 topic hz`` and ``echo`` do per message).
- ``bag``: the ``recorder`` records each topic from the simulator; bag bytes per
  particle-second at ``step_rate``.

``--smoke`` runs each at a tiny size in seconds. Goals (docs/PERFORMANCE.md): 100k over
1 Gbit/s >= 45 Hz, 1M locally >= 30 Hz, deserialize <= 10 ms, bag <= 30 % of the segments.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from rclpy.qos import ReliabilityPolicy

from benchmarks import rate as rate_bench
from benchmarks.common import add_domain, add_smoke, domains, times_ms
from particle_sim.ros.processes import stop_processes
from particle_sim.transport import qos
from particle_sim.transport.dds import PROFILE_ENV_VARS, config_path

SEGMENTS, CLOUD = 'particles/segments', 'particles/cloud'
TOPICS = (SEGMENTS, CLOUD)
# How the viewer reads each topic (transport/qos.py: SEGMENTS, CLOUD_READER).
VIEWER_QOS = {SEGMENTS: qos.SEGMENTS, CLOUD: qos.CLOUD_READER}
TARGET_HZ = 30.0  # the rate the 100 Mbit/s search looks for


def header(what):
    load = ', '.join(f'{x:.1f}' for x in os.getloadavg())
    print(f'# cloud benchmark: {what}; {os.cpu_count()} cores, load average {load}; '
          f'{time.strftime("%Y-%m-%d %H:%M:%S %Z")}', flush=True)


def simulator_argv(count, step_rate, backend='auto'):
    return [os.path.join(os.path.dirname(sys.executable), 'simulator'), '--ros-args',
            '--params-file', config_path('params.yaml'), '-p', f'particle_count:={count}',
            '-p', f'step_rate:={step_rate}', '-p', f'backend:={backend}']


def _depth(args, topic):
    return args.depth if args.depth else VIEWER_QOS[topic].depth


def _best_effort(args, topic):
    if args.reliability:
        return args.reliability == 'best_effort'
    return VIEWER_QOS[topic].reliability == ReliabilityPolicy.BEST_EFFORT


def _reader(args, topic):
    return f'{"best effort" if _best_effort(args, topic) else "reliable"} depth ' \
        f'{_depth(args, topic)}'


def measure(args, topic, domain, prefix=(), env=None, config='xml_reader'):
    """One counter process on ``topic`` against the running simulator: its JSON result."""
    sub = rate_bench._counter(domain, config, args.seconds, args.seconds + args.timeout,
                              _depth(args, topic), topic, prefix, env,
                              _best_effort(args, topic))
    return rate_bench._result(sub, args.seconds + args.timeout + 30)


def _line(label, topic, got):
    d = got.get('diagnostics', {})
    key = 'cloud' if topic == CLOUD else 'segments'
    steps = got.get('step_rates') or []
    stepped = f'{np.median(steps):5.1f}' if steps else '  n/a'
    print(f'{label} {topic:18s}: received {got.get("hz", 0.0):6.1f} Hz, '
          f'{got.get("bytes", 0) / 1e6:6.2f} MB frames, {got["frames"]:4d} frames in '
          f'{got.get("seconds", 0.0):4.1f} s; simulator stepped {stepped} Hz, step '
          f'{d.get("step_ms")} ms, fill {d.get(key + "_fill_ms")} ms, send '
          f'{d.get(key + "_publish_ms")} ms, superseded {d.get(key + "_superseded")}; '
          f'{_cpu(got)}load {os.getloadavg()[0]:.1f}', flush=True)


def _cpu(got):
    """CPU time per frame of the simulator (all threads, per step) and of the reader, and the
    rate both would reach on this machine's cores with nothing else running."""
    sim = got.get('diagnostics', {}).get('cpu_ms_per_step')
    reader = got.get('cpu_ms_per_frame')
    if sim is None or reader is None:
        return ''
    total = float(sim) + reader
    ceiling = 1e3 * (os.cpu_count() or 1) / total if total > 0 else float('inf')
    return (f'CPU per frame: simulator {float(sim):.1f} ms + reader {reader:.1f} ms '
            f'(at most {ceiling:.0f} Hz on {os.cpu_count()} cores); ')


def _ratio(label, hz):
    seg, cld = hz.get(SEGMENTS, 0.0), hz.get(CLOUD, 0.0)
    ratio = f'{cld / seg:.2f}x' if seg > 0 else 'inf (segments: no frame)'
    print(f'{label} cloud/segments: {cld:.1f} / {seg:.1f} Hz = {ratio}', flush=True)


def local(args):
    """The simulator and a subscriber process on this host (shared memory)."""
    header(f'local end to end at {args.counts} particles, step_rate {args.rate:g}')
    ids = domains(args, 160 + os.getpid() % 20)
    for count in args.counts:
        domain = next(ids)
        sim = subprocess.Popen(simulator_argv(count, args.rate, args.backend),
                               env=rate_bench._env(domain), stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
        hz = {}
        try:
            for topic in args.topics:
                got = measure(args, topic, domain)
                hz[topic] = got.get('hz', 0.0)
                _line(f'{count:8d} particles, {_reader(args, topic)}', topic, got)
        finally:
            stop_processes([sim], 10.0, group=False)
        _ratio(f'{count:8d} particles', hz)


def hosts(args):
    """Simulator on host A, counter on host B (private /dev/shm), shaped veth between."""
    from benchmarks.hosts import TwoHosts, missing

    why = missing()
    if why:
        print(f'hosts: skipped: {why}', flush=True)
        return
    header(f'two hosts, rates {args.rates}')
    ids = domains(args, 200 + os.getpid() % 20)
    for link in args.rates:
        with TwoHosts(rate=None if link == 'unshaped' else link, settle=args.settle) as h:
            print(f'{link:>9s}: hosts {h.ns_a} and {h.ns_b}', flush=True)
            if link == args.search_rate:
                _search(args, h, link, ids)
                continue
            hz = {}
            for topic in TOPICS:
                got = _remote(args, h, topic, args.count, next(ids))
                hz[topic] = got.get('hz', 0.0)
                _line(f'{link:>9s} {args.count:7d} particles, {_reader(args, topic)}',
                      topic, got)
            _ratio(f'{link:>9s} {args.count:7d} particles', hz)


def _remote(args, h, topic, count, domain):
    env = h.env(domain)
    if args.profile:  # instead of the package's own (which every process then keeps)
        env.update({name: os.path.abspath(args.profile) for name in PROFILE_ENV_VARS})
    sim = h.on_a(simulator_argv(count, args.rate, args.backend), env)
    try:
        got = measure(args, topic, domain, h.b_prefix(), env)
    finally:
        stop_processes([sim], 10.0, group=False)
    return got


def _search(args, h, link, ids):
    """Hz at a few counts around the link's byte limit; the count that reaches 30 Hz."""
    reach = {}
    for topic in TOPICS:
        bpp = 22 if topic == CLOUD else 80
        # A frame per 1/30 s at 12.2 MB/s of payload (100 Mbit/s less headers), then around it.
        guess = 12.2e6 / (TARGET_HZ * bpp)
        counts = sorted({max(100, int(round(guess * f, -2))) for f in args.search_factors})
        rows = []
        for count in counts:
            got = _remote(args, h, topic, count, next(ids))
            rows.append((count, got.get('hz', 0.0)))
            _line(f'{link:>9s} {count:7d} particles, {_reader(args, topic)}', topic, got)
        reach[topic] = crossing(rows, TARGET_HZ)
        print(f'{link:>9s} {topic}: {reach[topic]:.0f} particles at {TARGET_HZ:g} Hz '
              f'(interpolated over {", ".join(f"{c}: {z:.1f} Hz" for c, z in rows)})',
              flush=True)
    seg, cld = reach[SEGMENTS], reach[CLOUD]
    print(f'{link:>9s} particles at {TARGET_HZ:g} Hz, cloud/segments: {cld:.0f} / {seg:.0f} = '
          f'{cld / seg:.2f}x' if seg > 0 else f'{link}: segments never reached the target',
          flush=True)


def crossing(rows, target):
    """The count where measured Hz falls through ``target`` (linear between the two counts
    around it); the largest count at the target if all reach it, 0 if none does."""
    rows = sorted(rows)
    best = 0.0
    for (c0, h0), (c1, h1) in zip(rows, rows[1:]):
        if h0 >= target > h1:
            return c0 + (c1 - c0) * (h0 - target) / (h0 - h1)
    for c, z in rows:
        if z >= target:
            best = max(best, float(c))
    return best


def _median_ms(fn, repeat):
    times = times_ms(fn, repeat)
    return float(np.median(times)), float(np.min(times)), float(np.max(times))


def frames_of_a_step(count):
    """(cloud bytes, segments bytes) of one simulated step at ``count`` particles, built the
    way the simulator builds them (simulation/outputs.py)."""
    from particle_sim.core.colors import color_rows
    from particle_sim.core.sim_params import SimParams
    from particle_sim.core.system import ParticleSystem
    from particle_sim.simulation.outputs import CloudOutput, SegmentsOutput
    from particle_sim.wire import cloud, segment_frame

    ps = ParticleSystem(count, SimParams(), seed=1)
    for _ in range(30):
        ps.step()
    rows = color_rows('speed', age=ps.age, life=ps.life, v=ps.v, m=ps.m, speed_scale=8.0)
    cf = cloud.reuse(None, count)
    CloudOutput(None, lambda: 1).fill(cf, ps, rows, (1, 2))
    sf = segment_frame.reuse(None, count, 'map', 'segments', 0.02)
    sf.points[:] = ps.segments.reshape(sf.points.shape)
    SegmentsOutput(None, lambda: 1).fill(sf, ps, rows, (1, 2))
    return sf_bytes(cf), sf_bytes(sf)


def sf_bytes(frame):
    return frame.buffer.tobytes()


def deserialize(args):
    """rclpy's deserializer on one frame of each topic, in this process."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2
    from visualization_msgs.msg import MarkerArray

    header(f'rclpy deserialize_message, {args.count} particles')
    cloud_buf, seg_buf = frames_of_a_step(args.count)
    got = {}
    for topic, buf, cls, repeat in ((CLOUD, cloud_buf, PointCloud2, args.repeat),
                                    (SEGMENTS, seg_buf, MarkerArray, args.ros_repeat)):
        msg = deserialize_message(buf, cls)  # once first: loads the type support
        got[topic] = _median_ms(lambda b=buf, c=cls: deserialize_message(b, c), repeat)
        med, lo, hi = got[topic]
        size = len(msg.data) if cls is PointCloud2 else len(msg.markers[0].points)
        print(f'{topic:18s}: {len(buf) / 1e6:6.2f} MB, deserialize_message median {med:8.2f} '
              f'ms ({lo:.2f}-{hi:.2f}, {repeat} runs; {size} '
              f'{"data bytes" if cls is PointCloud2 else "points"})', flush=True)
    print(f'deserialize cloud/segments: {got[CLOUD][0]:.2f} / {got[SEGMENTS][0]:.1f} ms = '
          f'{got[SEGMENTS][0] / got[CLOUD][0]:.0f}x faster', flush=True)


def bag(args):
    """The recorder takes each topic in turn from one simulator; bytes per particle-second."""
    from mcap.reader import make_reader

    header(f'bag bytes, {args.count} particles at step_rate {args.rate:g}, '
           f'{args.seconds:g} s per topic')
    domain = next(domains(args, 180 + os.getpid() % 20))
    env = rate_bench._env(domain)
    tmp = tempfile.mkdtemp(prefix='bench_cloud_bag_', dir=args.dir)
    sim = subprocess.Popen(simulator_argv(args.count, args.rate, args.backend), env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    per = {}
    try:
        for topic in TOPICS:
            out = os.path.join(tmp, topic.replace('/', '_'))
            rec = subprocess.Popen(
                [os.path.join(os.path.dirname(sys.executable), 'recorder'), '--ros-args',
                 '-p', f'output:={out}', '-p', f'topics:=[{topic}]'],
                env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            _wait_for_bag(out, rec, args.timeout)
            time.sleep(args.seconds)
            rec.send_signal(2)
            log = rec.communicate(timeout=120)[0]
            size = sum(os.path.getsize(os.path.join(out, f)) for f in os.listdir(out))
            mcaps = [f for f in os.listdir(out) if f.endswith('.mcap')]
            with open(os.path.join(out, mcaps[0]), 'rb') as f:
                messages = make_reader(f).get_summary().statistics.message_count
            if not messages:
                raise SystemExit(f'{topic}: nothing recorded\n{log[-2000:]}')
            per_particle_frame = size / messages / args.count
            per[topic] = per_particle_frame * args.rate
            print(f'{topic:18s}: {messages:5d} frames, {size / 1e6:8.1f} MB bag, '
                  f'{per_particle_frame:6.2f} B per particle-frame, {per[topic]:8.0f} B per '
                  f'particle-second at {args.rate:g} Hz; 10 min at 100k: '
                  f'{per[topic] * 100_000 * 600 / 1e9:6.1f} GB', flush=True)
            shutil.rmtree(out)
    finally:
        stop_processes([sim], 10.0, group=False)
        shutil.rmtree(tmp, ignore_errors=True)
    print(f'bag bytes per particle-second cloud/segments: {per[CLOUD]:.0f} / {per[SEGMENTS]:.0f}'
          f' = {100 * per[CLOUD] / per[SEGMENTS]:.1f} %', flush=True)


def _wait_for_bag(out, rec, timeout):
    """Until the recorder has written its first message (the bag file has grown)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if rec.poll() is not None:
            raise SystemExit(f'recorder ended: {rec.communicate()[0][-2000:]}')
        files = [os.path.join(out, f) for f in os.listdir(out)] if os.path.isdir(out) else []
        if any(f.endswith('.mcap') and os.path.getsize(f) > 100_000 for f in files):
            return
        time.sleep(0.1)
    raise SystemExit('the recorder recorded nothing')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='cmd', required=True)

    def common(p, seconds):
        p.add_argument('--rate', type=float, default=60.0, help='step_rate [Hz]')
        p.add_argument('--seconds', type=float, default=seconds, help='counting window [s]')
        p.add_argument('--timeout', type=float, default=60.0,
                       help='start-up and discovery allowance [s]')
        p.add_argument('--backend', default='auto')
        p.add_argument('--depth', type=int, default=0,
                       help="reader depth for both topics (default: the viewer's)")
        p.add_argument('--reliability', choices=('reliable', 'best_effort'),
                       help="the readers' reliability (default: the viewer's for each topic)")
        add_domain(p)

    lo = sub.add_parser('local', help='end to end on this host')
    lo.add_argument('--counts', type=int, nargs='+', default=[100_000, 300_000, 1_000_000])
    lo.add_argument('--topics', nargs='+', choices=TOPICS, default=list(TOPICS),
                    help='the topics to measure, one at a time')
    common(lo, 8.0)
    add_smoke(lo, argv, counts=[2000], seconds=1.0)
    ho = sub.add_parser('hosts', help='two netns hosts on a shaped veth (root)')
    ho.add_argument('--rates', nargs='+', default=['1gbit', '100mbit'],
                    help="tbf rates in turn ('unshaped' for none)")
    ho.add_argument('--count', type=int, default=100_000, help='particles, except the search')
    ho.add_argument('--search-rate', default='100mbit',
                    help='the link on which the count reaching 30 Hz is searched')
    ho.add_argument('--search-factors', type=float, nargs='+', default=[0.7, 0.9, 1.1, 1.3],
                    help="counts tried, as factors of the link's byte limit at 30 Hz")
    ho.add_argument('--profile', help='a Fast DDS profile for every process on both hosts '
                    "instead of the package's (to compare profiles)")
    ho.add_argument('--settle', type=float, default=3.0,
                    help='wait after building the link before the first participant [s]')
    common(ho, 8.0)
    add_smoke(ho, argv, rates=['1gbit', '100mbit'], count=2000, seconds=1.0, settle=0.5,
              search_factors=[0.1])
    de = sub.add_parser('deserialize', help='rclpy deserialize_message of one frame')
    de.add_argument('--count', type=int, default=100_000)
    de.add_argument('--repeat', type=int, default=15)
    de.add_argument('--ros-repeat', type=int, default=3, help='repeats for the segments')
    add_smoke(de, argv, count=1000, repeat=3, ros_repeat=1)
    bg = sub.add_parser('bag', help='bag bytes per particle-second')
    bg.add_argument('--count', type=int, default=20_000)
    bg.add_argument('--dir', default=tempfile.gettempdir(), help='where bags are written')
    common(bg, 4.0)
    add_smoke(bg, argv, count=1000, seconds=1.0)
    args = ap.parse_args(argv)
    {'local': local, 'hosts': hosts, 'deserialize': deserialize, 'bag': bag}[args.cmd](args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
