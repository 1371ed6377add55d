"""Frames per second between processes: the Fast DDS profile and the simulator, end to end.

``python -m benchmarks.rate transport`` sends 8 MB (and 24 MB) MarkerArray frames,
reliable, from one process to another, under each DDS configuration (the shipped XML profile,
Fast DDS defaults, ``FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA``), and prints frames/s and loss.

``python -m benchmarks.rate e2e`` starts the ``simulator`` node at 100k particles and
60 Hz, then 300k, and counts the ``particles/segments`` frames another process receives.

``python -m benchmarks.rate storm`` steps the simulator without and then with a 10 kHz
setpoint storm. Each of the three takes ``--smoke`` (a tiny size, about a second of counting).

Each measurement runs in a private ``ROS_DOMAIN_ID`` (or all in ``--domain``) with localhost
discovery.
"""

import argparse
import gc
import json
import os
import subprocess
import sys
import time

import numpy as np

from benchmarks.common import add_domain, add_smoke, domains
from particle_sim.ros.processes import stop_processes
from particle_sim.transport.dds import config_path

TOPIC = 'particles/segments'
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # for -m benchmarks.rate


def _setup_env(config):
    """Apply one DDS configuration to this process before rclpy starts."""
    from particle_sim.transport.malloc_tuning import keep_frame_buffers

    keep_frame_buffers()  # as every node does (node_main.run)
    if config in ('xml', 'xml_async', 'xml_reader'):
        from particle_sim.transport.dds import apply_fastdds_profile

        # xml_reader: the profile of the nodes that receive frames (viewer, recorder)
        apply_fastdds_profile(role='reader' if config == 'xml_reader' else 'large')
        if config == 'xml_async':
            os.environ['RMW_FASTRTPS_PUBLICATION_MODE'] = 'ASYNCHRONOUS'
    elif config == 'large_data':
        os.environ['FASTDDS_BUILTIN_TRANSPORTS'] = 'LARGE_DATA'


def _stamp_decoder(topic):
    """(message type, bytes -> (stamp sec, nanosec)) for a particle topic, decoding the whole
    frame as the viewer does: ``particles/cloud`` (PointCloud2) or a MarkerArray topic."""
    if topic.endswith('cloud'):
        from sensor_msgs.msg import PointCloud2

        from particle_sim.wire.cloud import decode_cloud

        def cloud_stamp(buf):
            c = decode_cloud(buf)
            return c.stamp_sec, c.stamp_nanosec

        return PointCloud2, cloud_stamp
    from visualization_msgs.msg import MarkerArray

    from particle_sim.wire.markers import decode_marker_array

    def markers_stamp(buf):
        m = decode_marker_array(buf)[0]
        return m.stamp_sec, m.stamp_nanosec

    return MarkerArray, markers_stamp


def role_count(args):
    """Subscriber: count frames for ``--seconds`` after the first, print one JSON line."""
    _setup_env(args.config)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from particle_sim.transport import qos

    rclpy.init()
    node = rclpy.create_node('bench_counter')
    stamps = []
    msgtype, stamp_of = _stamp_decoder(args.topic)

    cpu = [0.0, 0.0]  # this process's CPU time [s] at the first and at the last frame

    def on_msg(buf):
        sec, nsec = stamp_of(buf)
        cpu[1] = time.process_time()
        if not stamps:
            cpu[0] = cpu[1]
        stamps.append((time.monotonic(), sec, nsec, len(buf)))

    node.create_subscription(msgtype, args.topic, on_msg,
                             qos.keep_last(args.depth, reliable=not args.best_effort), raw=True)
    diag = {}
    rates = []

    def on_diag(msg):
        for st in msg.status:
            if st.name.startswith('/simulator'):
                diag.clear()
                diag.update({kv.key: kv.value for kv in st.values})
                if stamps:  # only windows while frames flow
                    rates.append(float(diag.get('step_rate_hz', 'nan')))

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.DIAGNOSTICS)
    gc.freeze()  # as every node does (node_main.run)
    print('ready', flush=True)
    deadline = time.monotonic() + args.timeout
    while rclpy.ok() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if stamps and stamps[-1][0] - stamps[0][0] >= args.seconds:
            break
    t = np.array([s[0] for s in stamps])
    seq = np.array([s[1] for s in stamps])
    out = {'frames': len(stamps), 'diagnostics': diag, 'step_rates': rates[1:]}
    if len(stamps) > 1:
        span = t[-1] - t[0]
        out.update(hz=(len(t) - 1) / span, seconds=span, bytes=stamps[-1][3],
                   seq_span=int(seq[-1] - seq[0]) + 1,
                   cpu_ms_per_frame=1e3 * (cpu[1] - cpu[0]) / (len(t) - 1))
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def role_blast(args):
    """Publisher: send ``--mb``-sized frames as fast as possible (or at ``--rate``)."""
    _setup_env(args.config)
    import rclpy
    from visualization_msgs.msg import MarkerArray

    from particle_sim.transport import qos
    from particle_sim.wire.markers import encode_segments

    rclpy.init()
    node = rclpy.create_node('bench_blaster')
    pub = node.create_publisher(MarkerArray, TOPIC, qos.SEGMENTS)
    n = int(args.mb * 1e6 / 80)  # 80 bytes per segment: 2 points and 2 colours
    seg = np.random.default_rng(0).standard_normal((n, 2, 3))
    col = np.ones((n, 2, 4), np.float32)
    while pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    t_end = time.monotonic() + args.seconds
    seq = 0
    sent_t0 = time.monotonic()
    next_t = sent_t0
    while time.monotonic() < t_end:
        seq += 1
        pub.publish(encode_segments(seg, col, stamp=(seq, 0)))
        if period:
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    print(json.dumps({'sent': seq, 'sent_hz': seq / (time.monotonic() - sent_t0)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def role_storm(args):
    """Publish PointStamped emitter setpoints at ``--rate`` Hz (pre-serialized bytes)."""
    _setup_env(args.config)
    import rclpy
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import serialize_message

    from particle_sim.transport import qos

    rclpy.init()
    node = rclpy.create_node('bench_storm')
    pub = node.create_publisher(PointStamped, 'setpoints/emitter', qos.SETPOINTS)
    while pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    msgs = []
    for k in range(100):
        m = PointStamped()
        m.header.frame_id = 'map'
        m.point.x, m.point.z = -3.0 + 0.01 * k, 0.3
        msgs.append(serialize_message(m))
    period = 1.0 / args.rate
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < args.seconds:
        # Send in bursts of 10 to keep the loop's own overhead low.
        for _ in range(10):
            pub.publish(msgs[sent % 100])
            sent += 1
        wait = t0 + sent * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    print(json.dumps({'sent': sent, 'sent_hz': sent / (time.monotonic() - t0)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


def storm(args):
    """The simulator's step rate without and with a setpoint storm on setpoints/emitter."""
    ids = domains(args, 180 + os.getpid() % 10)
    bin_dir = os.path.dirname(sys.executable)
    for rate in (0.0, args.storm_rate):
        domain = next(ids)
        sim = subprocess.Popen(
            [os.path.join(bin_dir, 'simulator'), '--ros-args', '--params-file',
             config_path('params.yaml'), '-p', f'particle_count:={args.count}', '-p',
             f'step_rate:={args.rate}'],
            env=_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        storm_proc = None
        try:
            sub = _counter(domain, 'xml', args.seconds, args.seconds + 60)
            if rate:
                storm_proc = subprocess.Popen(
                    [sys.executable, '-m', 'benchmarks.rate', 'blow', '--rate',
                     str(rate), '--seconds', str(args.seconds + args.margin)],
                    env=_env(domain), stdout=subprocess.PIPE, text=True, cwd=REPO)
            got = _result(sub, args.seconds + 90)
            sent = _result(storm_proc, 60) if storm_proc else {'sent_hz': 0.0}
        finally:
            stop_processes([sim], 10.0, group=False)
        steps = got['step_rates']
        step_hz = float(np.median(steps)) if steps else float('nan')
        d = got['diagnostics']
        print(f'{args.count:7d} particles, storm {sent["sent_hz"]:7.0f} msg/s: stepped '
              f'{step_hz:6.1f} Hz (median of {len(steps)} diagnostics windows), received '
              f'{got.get("hz", 0):5.1f} Hz; last window: {d.get("setpoints_per_s")} setpoints/s'
              f' taken, step {d.get("step_ms")} ms, encode {d.get("encode_ms")} ms, publish '
              f'{d.get("publish_ms")} ms, dropped {d.get("dropped_steps")}', flush=True)


def _env(domain):
    env = dict(os.environ)
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_BUILTIN_TRANSPORTS'):
        env.pop(name, None)
    # LOCALHOST unless the caller chose a range (SUBNET checks discovery over UDP too).
    env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1',
               ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                            'LOCALHOST'))
    return env


def _counter(domain, config, seconds, timeout, depth=1, topic=TOPIC, prefix=(), env=None,
             best_effort=False):
    """A ``count`` process (``prefix`` runs it elsewhere, e.g. in a network namespace)."""
    p = subprocess.Popen([*prefix, sys.executable, '-m', 'benchmarks.rate', 'count',
                          '--config', config, '--seconds', str(seconds),
                          '--timeout', str(timeout), '--depth', str(depth), '--topic', topic,
                          *(['--best-effort'] if best_effort else [])],
                         env=env or _env(domain), stdout=subprocess.PIPE, text=True, cwd=REPO)
    assert p.stdout.readline().strip() == 'ready'
    return p


def _result(p, timeout):
    out, _ = p.communicate(timeout=timeout)
    return json.loads(out.strip().splitlines()[-1])


def transport(args):
    """8 MB and 24 MB frames under each DDS configuration."""
    rows = []
    ids = domains(args, 150 + os.getpid() % 40)
    for mb in args.sizes:
        for config in args.configs:
            domain = next(ids)
            sub = _counter(domain, config, args.seconds, args.seconds + 30)
            pub = subprocess.Popen(
                [sys.executable, '-m', 'benchmarks.rate', 'blast', '--config', config,
                 '--mb', str(mb), '--seconds', str(args.seconds + args.margin),
                 '--rate', str(args.rate)],
                env=_env(domain), stdout=subprocess.PIPE, text=True, cwd=REPO)
            sent = _result(pub, args.seconds + 60)
            got = _result(sub, 60)
            got.update(sent)
            hz = got.get('hz', 0.0)
            lost = 1 - got['frames'] / max(got.get('seq_span', 1), 1)
            rows.append((mb, config, hz, lost, got))
            print(f'{mb:5.1f} MB  {config:10s}  received {hz:6.1f} Hz  sent {sent["sent_hz"]:6.1f}'
                  f' Hz  lost {100 * lost:5.1f} % of frames in the window', flush=True)
    return rows


def e2e(args):
    """The simulator at each particle count; a counter process reports frames/s.

    The counter runs once per ``--depths`` entry against the same simulator: a reader queue of
    5 counts every frame that reaches the process; depth 1 (as the viewer subscribes) counts
    only the frames it takes before the next one replaces them.
    """
    bin_dir = os.path.dirname(sys.executable)
    ids = domains(args, 190 + os.getpid() % 10)
    for count in args.counts:
        domain = next(ids)
        sim = subprocess.Popen(
            [os.path.join(bin_dir, 'simulator'), '--ros-args', '--params-file', config_path(
                'params.yaml'), '-p', f'particle_count:={count}', '-p',
             f'step_rate:={args.rate}', '-p', f'backend:={args.backend}'],
            env=_env(domain), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            for depth in args.depths:
                sub = _counter(domain, 'xml', args.seconds, args.seconds + 60, depth)
                got = _result(sub, args.seconds + 90)
                _print_e2e(count, args.rate, depth, got)
        finally:
            stop_processes([sim], 10.0, group=False)


def _print_e2e(count, rate, depth, got):
    print(f'{count:8d} particles at step_rate {rate:.0f}, reader depth {depth}: received '
          f'{got.get("hz", 0):6.1f} Hz, {got.get("bytes", 0) / 1e6:5.1f} MB per frame, '
          f'{got["frames"]} frames in {got.get("seconds", 0):.1f} s', flush=True)
    d = got['diagnostics']
    if d:
        print(f'    simulator: {d.get("step_rate_hz")} Hz stepped, step {d.get("step_ms")} ms,'
              f' colour+copy {d.get("encode_ms")} ms, publish {d.get("publish_ms")} ms'
              f' (sender thread), waited {d.get("sender_wait_ms")} ms for a free frame,'
              f' backend {d.get("backend")}, dropped {d.get("dropped_steps_total")}', flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest='cmd', required=True)
    c = sub.add_parser('count')
    c.add_argument('--config', default='xml')
    c.add_argument('--seconds', type=float, default=5.0)
    c.add_argument('--timeout', type=float, default=60.0)
    c.add_argument('--depth', type=int, default=1, help='reader queue depth (keep-last)')
    c.add_argument('--topic', default=TOPIC, help='particles/segments or particles/cloud')
    c.add_argument('--best-effort', action='store_true', help='a best-effort reader')
    b = sub.add_parser('blast')
    b.add_argument('--config', default='xml')
    b.add_argument('--mb', type=float, default=8.0)
    b.add_argument('--seconds', type=float, default=8.0)
    b.add_argument('--rate', type=float, default=0.0)
    t = sub.add_parser('transport')
    t.add_argument('--sizes', type=float, nargs='+', default=[8.0, 24.0])
    t.add_argument('--configs', nargs='+', default=['xml', 'default', 'large_data'])
    t.add_argument('--seconds', type=float, default=5.0)
    t.add_argument('--rate', type=float, default=60.0, help='publish rate [Hz]; 0 = flat out')
    t.add_argument('--margin', type=float, default=4.0,
                   help='the sender runs this much longer than the count [s]')
    add_smoke(t, argv, sizes=[0.5], configs=['xml'], seconds=1.0, margin=1.5)
    w = sub.add_parser('blow')
    w.add_argument('--config', default='xml')
    w.add_argument('--rate', type=float, default=10_000.0)
    w.add_argument('--seconds', type=float, default=10.0)
    s = sub.add_parser('storm')
    s.add_argument('--count', type=int, default=20_000)
    s.add_argument('--rate', type=float, default=60.0)
    s.add_argument('--storm-rate', type=float, default=10_000.0)
    s.add_argument('--seconds', type=float, default=8.0)
    s.add_argument('--margin', type=float, default=8.0,
                   help='the storm runs this much longer than the count [s]')
    add_smoke(s, argv, count=2000, storm_rate=2000.0, seconds=2.5, margin=2.0)
    e = sub.add_parser('e2e')
    e.add_argument('--counts', type=int, nargs='+', default=[100_000, 300_000])
    e.add_argument('--rate', type=float, default=60.0)
    e.add_argument('--seconds', type=float, default=8.0)
    e.add_argument('--backend', default='auto')
    e.add_argument('--depths', type=int, nargs='+', default=[5, 1],
                   help='reader queue depths to count with, in turn')
    add_smoke(e, argv, counts=[2000], depths=[1], seconds=1.0)
    for p in (t, s, e):
        add_domain(p)
    args = ap.parse_args(argv)
    {'count': role_count, 'blast': role_blast, 'blow': role_storm, 'storm': storm,
     'transport': transport, 'e2e': e2e}[args.cmd](args)


if __name__ == '__main__':
    main()
