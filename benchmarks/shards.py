"""Shard scaling: total particles per second with 1, 2 and 4 simulator processes.

``python -m benchmarks.shards`` starts N ``simulator`` processes as ``demo --shards N``
does (``ros/launch_plan.shard``: namespace ``/shard<i>``, seed 1000+i, global setpoints and
scene), each with ``--per-shard`` particles and a
``step_rate`` far above what it can reach, so each steps as fast as it can (step, colours,
CDR encode and publish of ``particles/segments``). After a warm-up it averages every shard's
achieved ``step_rate_hz`` from ``/diagnostics`` and prints, per N: steps/s per shard, total
particles/s (sum of steps/s x particles) and the speed-up over one shard measured in the same
run. ``--numba-threads`` sets ``NUMBA_NUM_THREADS`` for the shards (the kernel is parallel).
This process subscribes to every shard's segments (raw bytes, like a viewer) and reports the
frames it received: the simulator skips colouring and encoding while nobody subscribes, so
``--no-subscribe`` measures the physics alone. The 1-minute load average is printed per row,
because other work on the machine shows in these figures.
Each configuration runs in a private ``ROS_DOMAIN_ID`` (or all in ``--domain``) with localhost
discovery. ``--smoke``: one shard of 1000 particles, measured for a second.
"""

import argparse
import os
import platform
import subprocess
import sys
import time

from benchmarks.common import add_domain, add_smoke, domains
from particle_sim.ros import launch_plan
from particle_sim.ros.processes import stop_processes
from particle_sim.transport import shards as sharding
from particle_sim.transport.dds import apply_fastdds_profile, config_path

UNREACHABLE_RATE = 10000.0  # [Hz] the step_rate maximum: every shard runs flat out
MS_KEYS = ('step_ms', 'encode_ms', 'publish_ms')  # per-step costs in the diagnostics


def shard_argv(exe_dir, i, particles, backend):
    """Shard i as the launch file and the demo start it (even alone: /shard0 for every N)."""
    node = launch_plan.shard(i, {'particle_count': particles, 'step_rate': UNREACHABLE_RATE,
                                 'backend': backend})
    return launch_plan.argv(node, exe_dir, config_path('params.yaml'))


def measure(shards, particles, seconds, warmup, env, backend, subscribe):
    """{shard namespace: [step_rate_hz samples]} and {ns: received frames/s} for one N."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from visualization_msgs.msg import MarkerArray

    from particle_sim.transport import qos

    exe_dir = os.path.dirname(sys.executable)
    procs = [subprocess.Popen(shard_argv(exe_dir, i, particles, backend), env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                              start_new_session=True) for i in range(shards)]
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('bench_shards', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    rates = {'/' + sharding.namespace(i): [] for i in range(shards)}
    received = {ns: 0 for ns in rates}
    costs = {key: [] for key in MS_KEYS}
    t_start = [None]

    alive = set()

    def on_diag(msg):
        for s in msg.status:
            ns = s.name.split('/simulator')[0]
            alive.add(ns)
            if ns in rates and t_start[0] is not None:
                kv = {k.key: k.value for k in s.values}
                rates[ns].append(float(kv['step_rate_hz']))
                for key in MS_KEYS:
                    costs[key].append(float(kv.get(key, 'nan')))

    def on_frame(ns):
        def cb(_buf):
            if t_start[0] is not None:
                received[ns] += 1
        return cb

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.keep_last(50))
    if subscribe:
        for ns, topic in zip(rates, sharding.segment_topics(shards)):
            node.create_subscription(MarkerArray, topic, on_frame(ns), qos.SEGMENTS, raw=True)
    try:
        # Warm up for `warmup` seconds after the last shard has reported (start-up, JIT).
        deadline = time.monotonic() + 120
        while not alive.issuperset(rates) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + warmup
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        t_start[0] = time.monotonic()
        # at least one 1 Hz diagnostics sample per shard, even when a loaded machine delays it
        # past a short window (--smoke measures 1 s)
        while time.monotonic() - t_start[0] < seconds or (
                not all(rates.values()) and time.monotonic() - t_start[0] < seconds + 10):
            ex.spin_once(timeout_sec=0.05)
        elapsed = time.monotonic() - t_start[0]
    finally:
        stop_processes(procs, timeout=10.0)
        node.destroy_node()
        ex.shutdown()
        ctx.try_shutdown()
    missing = [ns for ns, r in rates.items() if not r]
    if missing:
        raise RuntimeError(f'no diagnostics from {", ".join(missing)} (did they start?)')
    mean_ms = {key: sum(v) / len(v) for key, v in costs.items()}
    return rates, {ns: n / elapsed for ns, n in received.items()}, mean_ms


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--shards', type=int, nargs='+', default=[1, 2, 4])
    ap.add_argument('--per-shard', type=int, default=100_000, help='particles per shard')
    ap.add_argument('--seconds', type=float, default=8.0, help='measurement window [s]')
    ap.add_argument('--warmup', type=float, default=4.0,
                    help='settling time after every shard has reported [s]')
    ap.add_argument('--backend', default='auto', choices=['auto', 'numpy', 'numba'])
    ap.add_argument('--numba-threads', type=int, default=None)
    ap.add_argument('--no-subscribe', dest='subscribe', action='store_false',
                    help='no subscriber: the shards then skip encoding (physics only)')
    add_domain(ap)
    add_smoke(ap, argv, shards=[1], per_shard=1000, seconds=1.0, warmup=0.5)
    args = ap.parse_args(argv)

    env = dict(os.environ, PYTHONUNBUFFERED='1', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    apply_fastdds_profile(env)
    apply_fastdds_profile()
    if args.numba_threads:
        env['NUMBA_NUM_THREADS'] = str(args.numba_threads)
    print(f'# particle_sim shard scaling, {platform.node()}, {os.cpu_count()} CPUs, '
          f'{args.per_shard} particles per shard, backend {args.backend}, numba threads '
          f'{args.numba_threads or "default"}, subscriber {"yes" if args.subscribe else "no"}')
    print(f'{"shards":>6} {"particles":>10} {"steps/s per shard":>24} {"particles/s":>12} '
          f'{"speed-up":>8}' + (f' {"rx frames/s":>12}' if args.subscribe else '')
          + f' {"load":>5}  ms per step: physics / encode / publish')
    base = None
    results = {}
    ids = domains(args, 150 + os.getpid() % 60)
    for n in args.shards:
        env['ROS_DOMAIN_ID'] = str(next(ids))
        rates, rx, ms = measure(n, args.per_shard, args.seconds, args.warmup, env, args.backend,
                            args.subscribe)
        per = [sum(r) / len(r) for r in rates.values()]
        total = sum(per) * args.per_shard
        base = base or total  # the first configuration (1 shard by default)
        results[n] = total
        line = (f'{n:>6} {n * args.per_shard:>10} {" ".join(f"{x:.1f}" for x in per):>24} '
                f'{total:>12.3g} {total / base:>7.2f}x')
        if args.subscribe:
            line += f' {sum(rx.values()):>12.1f}'
        line += (f' {os.getloadavg()[0]:>5.1f}  '
                 + ' / '.join(f'{ms[k]:.2f}' for k in MS_KEYS))
        print(line, flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
