"""Two hosts on one machine for the cross-host benchmarks (root only): network namespaces A
(192.0.2.11) and B (192.0.2.12) joined by a veth pair, MTU 1500, each end shaped with ``tc
qdisc add dev <veth> root tbf rate <rate> burst 256kb latency 50ms`` (or unshaped), and a
224.0.0.0/4 route on each end for multicast discovery (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``).

Processes on A run in the machine's mount namespace; processes on B get a private tmpfs
``/dev/shm`` (``unshare -m``), so nothing reaches B through shared memory. The names carry this
process's pid, so two runs (or a test suite's multi-host test) never share a namespace, and
:meth:`TwoHosts.close` kills whatever still runs in them and deletes them.
"""

import os
import shutil
import signal
import subprocess
import time

from particle_sim.transport.dds import PROFILE_ENV_VARS

ADDR_A, ADDR_B = '192.0.2.11', '192.0.2.12'
BURST, LATENCY = '256kb', '50ms'


def missing(tools=('ip', 'tc', 'unshare')):
    """Why two hosts cannot be built here (root and ``tools`` are needed), or None."""
    if os.geteuid() != 0:
        return 'needs root: it creates network namespaces and a veth pair (run as root)'
    for tool in tools:
        if shutil.which(tool) is None:
            return f'needs the `{tool}` tool (apt install iproute2 util-linux)'
    return None


def sh(*cmd, check=True):
    """Run ``cmd``; a RuntimeError with its stderr when it fails and ``check``."""
    res = subprocess.run(cmd, capture_output=True, text=True)
    if check and res.returncode != 0:
        raise RuntimeError(f'`{" ".join(cmd)}` failed: {res.stderr.strip()}')
    return res


class TwoHosts:
    """A context manager: the namespaces exist inside ``with``, and are gone after it."""

    def __init__(self, rate=None, settle=3.0, mtu=1500, suffix=None):
        tag = suffix or str(os.getpid())
        self.ns_a, self.ns_b = f'psbench{tag}_a', f'psbench{tag}_b'
        self.veth_a, self.veth_b = f'pb{tag}a'[:15], f'pb{tag}b'[:15]
        self.rate, self.settle, self.mtu = rate, settle, mtu

    def __enter__(self):
        self.close()  # leftovers of a crashed run with the same names
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        time.sleep(self.settle)  # a fresh link: discovery right away sometimes misses a peer
        return self

    def __exit__(self, *exc):
        self.close()

    def _build(self):
        sh('ip', 'netns', 'add', self.ns_a)
        sh('ip', 'netns', 'add', self.ns_b)
        sh('ip', 'link', 'add', self.veth_a, 'netns', self.ns_a, 'type', 'veth', 'peer', 'name',
           self.veth_b, 'netns', self.ns_b)
        for ns, dev, addr in ((self.ns_a, self.veth_a, ADDR_A), (self.ns_b, self.veth_b, ADDR_B)):
            sh('ip', '-n', ns, 'link', 'set', dev, 'mtu', str(self.mtu))
            sh('ip', '-n', ns, 'addr', 'add', addr + '/24', 'dev', dev)
            sh('ip', '-n', ns, 'link', 'set', 'lo', 'up')
            sh('ip', '-n', ns, 'link', 'set', dev, 'up')
            sh('ip', '-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
            if self.rate:
                sh('ip', 'netns', 'exec', ns, 'tc', 'qdisc', 'add', 'dev', dev, 'root', 'tbf',
                   'rate', self.rate, 'burst', BURST, 'latency', LATENCY)

    def close(self):
        for ns in (self.ns_a, self.ns_b):
            for pid in sh('ip', 'netns', 'pids', ns, check=False).stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            sh('ip', 'netns', 'del', ns, check=False)  # the veth pair goes with it

    def env(self, domain):
        """The environment of a node on either host: SUBNET discovery in ``domain``, the
        package's profile chosen by each process (none inherited)."""
        env = {k: v for k, v in os.environ.items()
               if k not in PROFILE_ENV_VARS and k not in ('ROS_LOCALHOST_ONLY',
                                                          'ROS_STATIC_PEERS')}
        env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1',
                   ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
        return env

    def on_a(self, argv, env):
        """Start ``argv`` on host A."""
        return subprocess.Popen(['ip', 'netns', 'exec', self.ns_a, *argv], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def b_prefix(self):
        """argv prefix that runs a command on host B with a private /dev/shm."""
        return ['ip', 'netns', 'exec', self.ns_b, 'unshare', '-m', 'sh', '-c',
                'mount -t tmpfs tmpfs /dev/shm && exec "$@"', 'host_b']
