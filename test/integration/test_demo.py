"""The demo launcher: a headless run writes frames and a GIF; signals and dead nodes stop all."""

import os
import signal
import subprocess
import sys
import time

import pytest
from PIL import Image

from conftest import BIN, wait_for
from particle_sim.ros.processes import stop_processes

DEMO = os.path.join(BIN, 'demo')
NODES = ('simulator', 'curve_animator', 'viewer')


def node_pids(domain):
    """pids of particle_sim node processes started with this test's ROS_DOMAIN_ID."""
    pids = {}
    for pid in os.listdir('/proc'):
        if not pid.isdigit():
            continue
        try:
            cmd = open(f'/proc/{pid}/cmdline', 'rb').read().split(b'\0')
            env = open(f'/proc/{pid}/environ', 'rb').read().split(b'\0')
        except OSError:
            continue
        name = next((os.path.basename(c.decode()) for c in cmd[:2]
                     if os.path.basename(c.decode()) in NODES), None)
        if name and f'ROS_DOMAIN_ID={domain}'.encode() in env:
            pids[name] = int(pid)
    return pids


@pytest.fixture
def start_demo(ros_domain, tmp_path):
    """Start ``demo`` headless; whatever a test leaves running is stopped afterwards."""
    procs = []

    def start(*args):
        procs.append(subprocess.Popen(
            [DEMO, '--headless', 'true', '--particle-count', '3000', '--out', str(tmp_path),
             *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env=dict(os.environ, PYTHONUNBUFFERED='1')))
        return procs[-1]

    yield start
    stop_processes(procs, timeout=30.0, group=False)  # the demo shares our process group
    for pid in node_pids(ros_domain).values():
        os.kill(pid, signal.SIGKILL)


def test_headless_run_writes_frames_and_an_animation(ros_domain, tmp_path, start_demo):
    demo = start_demo('--duration', '4')
    out, _ = demo.communicate(timeout=120)
    assert demo.returncode == 0, out
    frames = sorted((tmp_path / 'frames').glob('*.png'))
    assert len(frames) >= 5, out
    gif = Image.open(tmp_path / 'demo.gif')
    assert gif.n_frames >= 3  # identical frames (before the first data) are merged
    assert f'ROS_DOMAIN_ID={ros_domain}' in out and 'demo.gif' in out
    lit = [(Image.open(f).convert('L').point(lambda v: v > 60 and 255).getbbox()) for f in
           frames[-2:]]
    assert all(lit), 'the last frames are blank'
    assert not node_pids(ros_domain), 'a node outlived the demo'


def test_sigterm_stops_every_node_and_says_so(ros_domain, tmp_path, start_demo):
    demo = start_demo('--duration', '0')
    wait_for(lambda: len(node_pids(ros_domain)) == 3, 60, what='three node processes')
    wait_for(lambda: list((tmp_path / 'frames').glob('*.png')), 60, what='a first frame')
    demo.send_signal(signal.SIGTERM)
    out, _ = demo.communicate(timeout=60)
    assert demo.returncode == 128 + signal.SIGTERM, out
    assert 'stopping on SIGTERM' in out
    assert not node_pids(ros_domain), 'a node outlived the demo'


def test_a_dead_node_is_named_and_the_others_are_stopped(ros_domain, tmp_path, start_demo):
    demo = start_demo('--duration', '0')
    pids = wait_for(lambda: (p := node_pids(ros_domain)) and len(p) == 3 and p, 60,
                    what='three node processes')
    os.kill(pids['simulator'], signal.SIGKILL)
    out, _ = demo.communicate(timeout=60)
    assert demo.returncode == 1, out
    assert 'simulator exited with signal SIGKILL' in out
    assert not node_pids(ros_domain), 'a node outlived the demo'


@pytest.mark.skipif(sys.platform != 'linux', reason='parent-death signal is Linux only')
def test_killing_the_demo_itself_leaves_no_orphans(ros_domain, tmp_path, start_demo):
    demo = start_demo('--duration', '0')
    wait_for(lambda: len(node_pids(ros_domain)) == 3, 60, what='three node processes')
    demo.kill()
    demo.wait(10)
    deadline = time.monotonic() + 20
    while node_pids(ros_domain) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not node_pids(ros_domain), 'nodes were orphaned by a SIGKILLed demo'


def node_environ(pid):
    raw = open(f'/proc/{pid}/environ', 'rb').read().split(b'\0')
    return dict(e.decode().split('=', 1) for e in raw if b'=' in e)


@pytest.mark.parametrize('extra, want', [((), 'LOCALHOST'),
                                         (('--discovery-range', 'subnet'), 'SUBNET')])
def test_the_nodes_discover_on_this_machine_unless_asked(ros_domain, start_demo, monkeypatch,
                                                         extra, want):
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE')  # a user who set nothing
    demo = start_demo('--duration', '0', '--no-viewer', *extra)
    pids = wait_for(lambda: (p := node_pids(ros_domain)) and len(p) == 2 and p, 60,
                    what='the simulator and the curve animator')
    for pid in pids.values():
        assert node_environ(pid)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == want
    demo.send_signal(signal.SIGTERM)
    out, _ = demo.communicate(timeout=60)
    assert f'discovery {want}' in out, out
