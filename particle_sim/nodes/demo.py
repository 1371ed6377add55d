"""``demo``: start simulator, curve_animator and viewer as three processes, and supervise them.

With a display the viewer opens its window; without one it renders headless for ``--duration``
seconds, and the demo turns the PNG frames into ``out/demo.gif``. Ctrl-C or SIGTERM stops every
node cleanly; if one node dies, the demo says which and why, and stops the others.

The nodes discover each other on this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
unless ``--discovery-range`` or the variable asks otherwise (docs/security.md).

Exit status: 0 when the run ended normally, 1 when a node failed, 2 (one line) when an argument
or a node's configuration is wrong, 128 + signal when stopped.
"""

import argparse
import ctypes
import glob
import os
import signal
import subprocess
import sys
import time

from particle_sim.ros import deps, launch_plan, ros_args
from particle_sim.ros.processes import stop_processes
from particle_sim.transport.dds import apply_fastdds_profile, config_path
from particle_sim.transport.discovery import RANGES, VARIABLE, discovery_range

NODES = ('simulator', 'curve_animator', 'viewer')
_PR_SET_PDEATHSIG = 1


def _die_with_parent():
    """In the child: get SIGTERM if the demo itself dies, so no node is orphaned."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def pick_domain(environ, probe_seconds=1.5, tries=5):
    """A ROS_DOMAIN_ID: the user's, or the first candidate where no participant answers."""
    if environ.get('ROS_DOMAIN_ID'):
        return int(environ['ROS_DOMAIN_ID'])
    import rclpy
    from rclpy.context import Context

    start = os.getpid() % 90
    for i in range(tries):
        domain = 10 + (start + 17 * i) % 90
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node('particle_sim_demo_probe', context=ctx)
            deadline = time.monotonic() + probe_seconds
            busy = False
            while time.monotonic() < deadline and not busy:
                time.sleep(0.1)
                busy = len(node.get_node_names()) > 1
            node.destroy_node()
        finally:
            ctx.try_shutdown()
        if not busy:
            return domain
    return domain


def node_commands(args, exe_dir):
    """``[(label, argv)]`` for every process of the demo, from the launch file's plan."""
    options = launch_plan.Options(
        curve_file=args.curve_file or '', particle_count=args.particle_count,
        headless=args.headless, use_viewer=args.viewer, shards=args.shards)
    viewer = {'output_dir': os.path.abspath(args.frames)}
    if args.headless:
        # 5 frames a second make a smooth animation; the duration ends the viewer, then the demo
        viewer.update(duration=float(args.duration), frame_interval=0.2)
    return [(node.label, launch_plan.argv(node, exe_dir, args.params))
            for node in launch_plan.plan(options, {}, viewer)]


class Supervisor:
    """Runs the node processes, watches them, and stops them all together."""

    def __init__(self, commands, env, log_dir):
        self.commands = commands
        self.env = env
        self.log_dir = log_dir
        self.procs = {}
        self.logs = {}
        self.signal = None

    def start(self):
        os.makedirs(self.log_dir, exist_ok=True)
        for name, argv in self.commands:
            log = open(os.path.join(self.log_dir, f'{name}.log'), 'w+b')
            self.logs[name] = log
            # Own process group: Ctrl-C reaches the demo only, which stops the nodes in order.
            self.procs[name] = subprocess.Popen(
                argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True, preexec_fn=_die_with_parent)

    def tail(self, name, lines=6):
        log = self.logs[name]
        log.flush()
        log.seek(0)
        text = log.read().decode(errors='replace').strip().splitlines()
        return '\n'.join('    ' + s for s in text[-lines:])

    def wait(self, deadline=None, finisher=None):
        """Block until a stop signal, a node exit or ``deadline``; return the exit status."""
        while True:
            if self.signal is not None:
                print(f'demo: stopping on {signal.Signals(self.signal).name}', flush=True)
                return 128 + self.signal
            for name, p in self.procs.items():
                code = p.poll()
                if code is None:
                    continue
                if name == finisher and code == 0:
                    return 0
                if code == 2:  # the node refused its configuration, in one line
                    last = self.tail(name, 1).strip().split(': error: ', 1)[-1]
                    print(f'demo: error: {name}: {last or "exited with status 2"}',
                          file=sys.stderr, flush=True)
                    return 2
                why = f'signal {signal.Signals(-code).name}' if code < 0 else f'status {code}'
                print(f'demo: {name} exited with {why}; stopping the other nodes.\n'
                      f'  last output of {name}:\n{self.tail(name)}', file=sys.stderr,
                      flush=True)
                return 1
            if deadline is not None and time.monotonic() > deadline:
                return 0
            time.sleep(0.1)

    def stop(self, timeout=8.0):
        """SIGTERM every node still running, then SIGKILL what has not exited by ``timeout``."""
        names = {p.pid: name for name, p in self.procs.items()}

        def say(p):
            print(f'demo: {names[p.pid]} did not stop in {timeout} s; killing it',
                  file=sys.stderr)

        stop_processes(self.procs.values(), timeout, on_kill=say)


def make_gif(frame_dir, path, max_frames=120, fps=10):
    """Assemble the headless PNG frames into an animated GIF; return its path or None."""
    frames = sorted(glob.glob(os.path.join(frame_dir, '*.png')))
    if not frames:
        return None
    from PIL import Image

    step = max(1, len(frames) // max_frames)
    images = [Image.open(f).convert('RGB') for f in frames[::step]]
    images = [im.quantize(colors=255, method=Image.Quantize.MEDIANCUT) for im in images]
    images[0].save(path, save_all=True, append_images=images[1:], duration=1000 // fps,
                   loop=0)
    return path


class _Parser(argparse.ArgumentParser):
    """argparse, but a mistake is one line (no usage block) and exit status 2."""

    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def parse_args(argv, environ):
    ap = _Parser(prog='demo', description=__doc__.splitlines()[0],
                 epilog='Each node lists its own parameters: simulator --help, '
                 'curve_animator --help, viewer --help.')
    ap.add_argument('--particle-count', type=int, default=None,
                    help='total particles (split over shards); default from the params file')
    ap.add_argument('--curve-file', default=None, help='curve file for the animator')
    ap.add_argument('--headless', choices=['auto', 'true', 'false'], default='auto',
                    help='render to PNG frames instead of a window (auto: when no display)')
    ap.add_argument('--duration', type=float, default=10.0,
                    help='headless run length in seconds (0: until stopped)')
    ap.add_argument('--shards', type=int, default=1, help='number of simulator processes')
    ap.add_argument('--no-viewer', dest='viewer', action='store_false',
                    help='run only the simulator(s) and the curve animator')
    ap.add_argument('--params', default=config_path('params.yaml'), help='ROS params file')
    ap.add_argument('--out', default='out', help='folder for frames, GIF and node logs')
    ap.add_argument('--discovery-range', type=str.upper, choices=RANGES, default=None,
                    help=f'how far DDS discovery reaches (default: {VARIABLE} if set, else '
                    'LOCALHOST; SUBNET for several machines, see docs/distributed.md)')
    args = ap.parse_args(argv)
    try:
        args.discovery_range = discovery_range(environ, args.discovery_range)
    except ValueError as e:
        ap.error(str(e))
    args.headless = (not launch_plan.has_display(environ)) if args.headless == 'auto' \
        else args.headless == 'true'
    args.frames = os.path.join(args.out, 'frames')
    # the launch file's checks, so that both refuse the same values with the same words
    bad = launch_plan.problems(launch_plan.Options(
        curve_file=args.curve_file or '', particle_count=args.particle_count,
        shards=args.shards), spell=lambda name, value: f"--{name.replace('_', '-')} {value}")
    if bad:
        ap.error('; '.join(bad))
    if args.duration < 0:
        ap.error(f'--duration {args.duration:g}: must be >= 0')
    try:
        ros_args.check_params_file(args.params, flag='--params')
        ros_args.check_environment(environ)
    except ros_args.ArgumentError as e:
        ap.error(str(e).replace(' (see --help)', ''))
    return args


def main(argv=None):
    env = dict(os.environ)
    args = parse_args(sys.argv[1:] if argv is None else argv, env)
    if args.headless and args.viewer and deps.missing('PIL'):  # the GIF, after the run
        print(f'demo: error: {deps.missing_line("PIL")}', file=sys.stderr)
        return 2
    # Each node applies the package profile that fits its role, unless the user set one; the
    # probe only takes part in discovery.
    apply_fastdds_profile(role='udp')
    # The nodes and the domain probe discover as far as asked, by default this machine only.
    env[VARIABLE] = os.environ[VARIABLE] = args.discovery_range
    env['ROS_DOMAIN_ID'] = str(pick_domain(env))
    env['PYTHONUNBUFFERED'] = '1'
    os.makedirs(args.frames, exist_ok=True)
    for old in glob.glob(os.path.join(args.frames, '*.png')):
        os.remove(old)
    exe_dir = os.path.dirname(os.path.abspath(sys.argv[0])) if argv is None else \
        os.path.dirname(sys.executable)
    sup = Supervisor(node_commands(args, exe_dir), env, os.path.join(args.out, 'logs'))

    def on_signal(signum, _frame):
        sup.signal = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    mode = f'headless for {args.duration:g} s' if args.headless else 'in a window'
    print(f'demo: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, discovery {env[VARIABLE]}, '
          f'{args.shards} simulator(s), '
          f'viewer {mode}; logs in {os.path.join(args.out, "logs")}', flush=True)
    sup.start()
    # A headless viewer stops itself after --duration; the extra margin covers its start-up.
    deadline = (time.monotonic() + args.duration + 60) if args.headless and args.duration > 0 \
        else None
    status = sup.wait(deadline, finisher='viewer' if args.viewer else None)
    sup.stop()
    if args.headless and args.viewer and status != 2:
        n = len(glob.glob(os.path.join(args.frames, '*.png')))
        gif = make_gif(args.frames, os.path.join(args.out, 'demo.gif'))
        print(f'demo: {n} PNG frames in {os.path.abspath(args.frames)}'
              + (f'; animation: {os.path.abspath(gif)}' if gif else ''), flush=True)
        if n == 0 and status == 0:
            print('demo: the viewer wrote no frames', file=sys.stderr)
            status = 1
    return status


if __name__ == '__main__':
    raise SystemExit(main())
