"""What LOCALHOST discovery gives and what it does not (root only; two network namespaces, as
in test_multihost.py): a simulator on host A with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
(the default of ``make demo`` and the launch file) is not found by host B's multicast
discovery, but B still reaches it by naming A in ``ROS_STATIC_PEERS``: the range limits what A
announces, it is no access control (docs/security.md)."""

import json
import os
import subprocess
import sys

import pytest
from test_multihost import TOOLS, Hosts, build_namespaces, teardown_namespaces

from benchmarks.hosts import missing
from conftest import FIXTURES

PROBE = os.path.join(FIXTURES, 'graph_probe.py')


@pytest.fixture
def hosts(tmp_path):
    why = missing(TOOLS)
    if why:
        pytest.skip(why)
    teardown_namespaces()
    h = None
    try:
        build_namespaces()
        h = Hosts(str(tmp_path))
        yield h
    finally:
        if h is not None:
            h.close()
        teardown_namespaces()


def probe_from_b(hosts, seconds, **env):
    res = subprocess.run(hosts.on_b_argv(sys.executable, PROBE, '--seconds', str(seconds)),
                         env=dict(hosts.env, **env), capture_output=True, text=True,
                         timeout=seconds + 60)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith('{')]
    assert res.returncode == 0 and lines, res.stdout + res.stderr + hosts.logs()
    return json.loads(lines[-1])


def test_localhost_hides_a_from_multicast_but_not_from_a_static_peer(hosts):
    hosts.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    hosts.on_a('simulator', '--ros-args', '-p', 'particle_count:=100', '-p', 'backend:=numpy')
    hosts.env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    hidden = probe_from_b(hosts, 8.0)
    assert hidden['found_after_s'] is None, hidden
    peer = probe_from_b(hosts, 20.0, ROS_STATIC_PEERS='192.0.2.1')
    assert peer['found_after_s'] is not None, (peer, hosts.logs())
