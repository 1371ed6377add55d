"""Two hosts on one machine: network namespaces joined by a veth pair (root only).

Host A (192.0.2.1) runs ``simulator`` and ``curve_animator``; host B (192.0.2.2) runs a
headless ``viewer`` (drawing ``particles/cloud``, its default) and a parameter client
(test/fixtures/multihost_client.py) that takes both particle topics. B's processes
share a private mount namespace with their own tmpfs ``/dev/shm``, so Fast DDS cannot hand
samples over through shared memory: whatever B receives crossed the veth, and the veth's byte
counter is checked to prove it. Discovery is multicast (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, a
224.0.0.0/4 route on the veth) in a private ``ROS_DOMAIN_ID``; every process uses the package's
Fast DDS profile. The namespaces are torn down by a finalizer, and leftovers of a crashed run
are removed by name first.

Each node also answers a `ros2 param set` from the other host whose reply reader it learns of
about a second after the request (iptables drops the reader's first announcement): the
package's profiles let a service wait 3 s for the reader, where Fast DDS's 100 ms drops the
answer and leaves the client waiting forever.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from benchmarks.hosts import missing, sh
from conftest import BIN, FIXTURES, REPO, SLOT, _next_domain
from fixtures.viewer_probe import changed_pixels, has_no_data_caption, load, pngs
from particle_sim.ros.processes import stop_processes
from particle_sim.transport.dds import PROFILE_ENV_VARS, profile_path

PARAMS = os.path.join(REPO, 'config', 'params.yaml')
# Names carry the suite's slot, so two suites on one machine build separate hosts.
NS_A, NS_B = f'psim{SLOT}_hostA', f'psim{SLOT}_hostB'
VETH_A, VETH_B = f'psim{SLOT}_vA', f'psim{SLOT}_vB'
ADDR_A, ADDR_B = '192.0.2.1/24', '192.0.2.2/24'
PARTICLES, NEW_PARTICLES = 4000, 2500
STEP_RATE = 30.0  # [Hz] published by A
TOOLS = ('ip', 'unshare', 'nsenter')  # what building the hosts needs (benchmarks/hosts.py)
MIN_RATE = 10.0  # [Hz] floor for what B receives (a third of STEP_RATE: 2 loaded cores)


def teardown_namespaces():
    """Kill what still runs in our namespaces (a crashed earlier run too), then delete them."""
    for ns in (NS_A, NS_B):
        pids = sh('ip', 'netns', 'pids', ns, check=False).stdout.split()
        for pid in pids:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
        sh('ip', 'netns', 'del', ns, check=False)  # also removes the veth pair


def build_namespaces():
    res = sh('ip', 'netns', 'add', NS_A, check=False)
    if res.returncode != 0:  # root without CAP_SYS_ADMIN, e.g. an unprivileged container
        pytest.skip(f'cannot create network namespaces here: {res.stderr.strip()}')
    sh('ip', 'netns', 'add', NS_B)
    sh('ip', 'link', 'add', VETH_A, 'netns', NS_A, 'type', 'veth', 'peer', 'name', VETH_B,
       'netns', NS_B)
    for ns, dev, addr in ((NS_A, VETH_A, ADDR_A), (NS_B, VETH_B, ADDR_B)):
        sh('ip', '-n', ns, 'addr', 'add', addr, 'dev', dev)
        sh('ip', '-n', ns, 'link', 'set', 'lo', 'up')
        sh('ip', '-n', ns, 'link', 'set', dev, 'up')
        sh('ip', '-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)  # DDS discovery


def rx_bytes(ns, dev):
    (link,) = json.loads(sh('ip', '-n', ns, '-j', '-s', 'link', 'show', 'dev', dev).stdout)
    return link['stats64']['rx']['bytes']


class Hosts:
    """Processes on host A (``ip netns exec``) and on host B (entering B's holder process)."""

    def __init__(self, tmp):
        self.tmp = tmp
        self.procs = []
        self.env = {k: v for k, v in os.environ.items()
                    if k not in PROFILE_ENV_VARS and k != 'ROS_LOCALHOST_ONLY'}
        self.env.update(ROS_DOMAIN_ID=str(_next_domain()), PYTHONUNBUFFERED='1',
                        ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
        # B's mount namespace with a private /dev/shm lives as long as this sleeping holder.
        self.holder = self._popen('holder_b', 'ip', 'netns', 'exec', NS_B, 'unshare', '-m',
                                  'sh', '-c', 'mount -t tmpfs tmpfs /dev/shm && exec sleep 3600')
        deadline = time.monotonic() + 10
        while self._comm(self.holder.pid) != 'sleep':
            assert self.holder.poll() is None and time.monotonic() < deadline, \
                'host B holder did not start: ' + self.log(self.holder)
            time.sleep(0.02)

    @staticmethod
    def _comm(pid):
        try:
            with open(f'/proc/{pid}/comm') as f:
                return f.read().strip()
        except OSError:
            return None

    def _popen(self, name, *argv):
        log = open(os.path.join(self.tmp, f'{name}.log'), 'w+')
        p = subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        p.name, p.logfile = name, log
        self.procs.append(p)
        return p

    def on_a(self, exe, *args):
        return self._popen(exe, 'ip', 'netns', 'exec', NS_A, os.path.join(BIN, exe), *args)

    def on_b_argv(self, *argv):
        return ['nsenter', '-t', str(self.holder.pid), '-m', '-n', *argv]

    def on_b(self, name, *argv):
        return self._popen(name, *self.on_b_argv(*argv))

    def b_shm_dev(self):
        return os.stat(f'/proc/{self.holder.pid}/root/dev/shm').st_dev

    @staticmethod
    def log(p):
        p.logfile.flush()
        p.logfile.seek(0)
        return f'\n--- {p.name} (exit {p.poll()}) ---\n' + p.logfile.read()[-3000:]

    def logs(self):
        return ''.join(self.log(p) for p in self.procs)

    def close(self):
        stop_processes(reversed(self.procs), timeout=10.0)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """Build both hosts, start every node, run B's client once; yield what was observed."""
    why = missing(TOOLS)
    if why:
        pytest.skip(why)
    teardown_namespaces()  # leftovers of a crashed run, by name
    tmp = str(tmp_path_factory.mktemp('multihost'))
    frames_dir = os.path.join(tmp, 'frames')
    hosts = None
    try:
        build_namespaces()
        hosts = Hosts(tmp)
        hosts.on_a('simulator', '--ros-args', '--params-file', PARAMS,
                   '-p', f'particle_count:={PARTICLES}', '-p', f'step_rate:={STEP_RATE}')
        hosts.on_a('curve_animator', '--ros-args', '--params-file', PARAMS)
        viewer = hosts.on_b('viewer', os.path.join(BIN, 'viewer'), '--ros-args',
                            '-p', 'headless:=true', '-p', f'output_dir:={frames_dir}',
                            '-p', 'frame_interval:=0.5', '-p', 'width:=320', '-p', 'height:=240')
        rx0 = rx_bytes(NS_B, VETH_B)
        client = subprocess.run(
            hosts.on_b_argv(sys.executable, os.path.join(FIXTURES, 'multihost_client.py'),
                            '--count', str(NEW_PARTICLES), '--seconds', '3'),
            env=hosts.env, capture_output=True, text=True, timeout=120)
        rx1 = rx_bytes(NS_B, VETH_B)
        lines = [ln for ln in client.stdout.splitlines() if ln.startswith('{')]
        assert client.returncode == 0 and lines, \
            f'client failed:\n{client.stdout}\n{client.stderr}' + hosts.logs()
        seen = json.loads(lines[-1])
        # Two viewer frames after the client is done: the viewer draws live data from A.
        done_at = len(pngs(frames_dir))
        deadline = time.monotonic() + 15
        while len(pngs(frames_dir)) < done_at + 2:
            assert viewer.poll() is None and time.monotonic() < deadline, \
                'viewer on B wrote no new frames' + hosts.logs()
            time.sleep(0.1)
        yield {'client': seen, 'rx_delta': rx1 - rx0, 'frames_dir': frames_dir,
               'b_shm_dev': hosts.b_shm_dev(), 'hosts': hosts}
    finally:
        if hosts is not None:
            hosts.close()
        teardown_namespaces()


def test_b_is_isolated_from_a_shared_memory(run):
    assert run['b_shm_dev'] != os.stat('/dev/shm').st_dev, 'host B shares /dev/shm with A'
    # The client applied the package's Fast DDS profile, like every node does.
    assert run['client']['profile'] == profile_path()


def test_segments_cross_the_veth_at_a_stated_rate(run):
    c = run['client']
    print(f"\nB receives {c['rate_hz']:.1f} Hz of {c['window_bytes'] / c['window_frames']:.0f}"
          f"-byte frames (A publishes {STEP_RATE:g} Hz); first frame after "
          f"{c['first_frame_s']:.1f} s; veth B rx {run['rx_delta'] / 1e6:.1f} MB")
    assert c['rate_hz'] >= MIN_RATE
    assert c['points_before'] == 2 * PARTICLES
    # No other path exists: the bytes B's readers got all came in through its veth.
    assert run['rx_delta'] >= c['window_bytes'] > 0


def test_the_cloud_crosses_the_veth_at_a_stated_rate(run):
    c = run['client']
    print(f"\nB receives the cloud at {c['cloud_rate_hz']:.1f} Hz, "
          f"{c['cloud_window_bytes'] / c['cloud_window_frames']:.0f}-byte frames")
    assert c['cloud_rate_hz'] >= MIN_RATE
    assert c['cloud_particles_before'] == PARTICLES
    assert c['cloud_window_bytes'] / c['cloud_window_frames'] < 22 * PARTICLES + 400
    assert run['rx_delta'] >= c['window_bytes'] + c['cloud_window_bytes']


def test_parameter_set_from_b_changes_the_simulator_on_a(run):
    c = run['client']
    assert c['set_ok'], c['set_reason']
    assert c['points_after'] == 2 * NEW_PARTICLES
    assert c['cloud_particles_after'] == NEW_PARTICLES


def test_b_sees_the_setpoints(run):
    pts = run['client']['setpoints']
    assert len(pts) == 10
    assert all(abs(x) < 100 for p in pts for x in p)
    assert len({tuple(p) for p in pts}) > 1, 'the emitter setpoint does not move'


def test_viewer_on_b_draws_live_frames(run):
    files = pngs(run['frames_dir'])
    a, b = load(files[-2]), load(files[-1])
    assert not has_no_data_caption(b), 'viewer on B says "no data"'
    assert changed_pixels(a, b) > 50, 'viewer on B shows a frozen picture'


LATE_READER = [  # (server node, the host it runs on, a parameter of it, a new value)
    ('viewer', 'B', 'point_size', 7.0),
    ('simulator', 'A', 'line_width', 0.025),
    ('curve_animator', 'A', 't_increment', 0.004),
]


@pytest.mark.parametrize('server, host, name, value', LATE_READER)
def test_a_parameter_set_is_answered_when_the_reply_reader_is_announced_late(
        run, server, host, name, value):
    """One node per Fast DDS profile (reader, large, small) answers a client on the other host
    whose reply reader's announcement was dropped once (test/fixtures/late_reader_client.py)."""
    if shutil.which('iptables') is None:
        pytest.skip('needs the `iptables` tool (apt install iptables)')
    hosts = run['hosts']
    argv = [sys.executable, os.path.join(FIXTURES, 'late_reader_client.py'), '--node', server,
            '--name', name, '--value', json.dumps(value)]
    if host == 'A':
        argv = hosts.on_b_argv(*argv, '--dev', VETH_B)
    else:
        argv = ['ip', 'netns', 'exec', NS_A, *argv, '--dev', VETH_A]
    res = subprocess.run(argv, env=hosts.env, capture_output=True, text=True, timeout=60)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith('{')]
    assert res.returncode == 0 and lines, res.stdout + res.stderr + hosts.logs()
    out = json.loads(lines[-1])
    print(f'\n{server}: reply {out["reply_s"]} s after the request, {out["dropped"]} '
          'announcement(s) of the reader dropped')
    assert out['dropped'] >= 1, out  # else the server knew the reader in time: no test
    assert out['reply_s'] is not None, f'{server} dropped its answer' + hosts.logs()
    assert out['successful'], out
