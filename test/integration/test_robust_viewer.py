"""The viewer against hostile input and bad settings (issue 14), as a headless process:

- a 1M-point SPHERE_LIST on ``scene/markers`` is refused at once (over the layer caps) with a
  throttled warning and a count in the viewer's ``/diagnostics``; the particles keep arriving
  and the frames never say "no data"; a layer within the caps is drawn;
- ``output_dir`` that cannot be written: one line and exit status 2 at start-up; at run time a
  set outside ``output_roots`` or into a non-directory is refused (the reason says nothing
  about the file), a write that fails is warned about once, not every frame, and a headless
  run that wrote nothing exits with status 1;
- a new ``frame_interval`` takes effect from the last PNG, not after the old interval.
"""

import os
import shutil
import subprocess
import time

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from conftest import BIN
from fixtures.node_client import NodeClient
from fixtures.viewer_probe import has_no_data_caption, load, pngs
from particle_sim.viewer.layers import MAX_LAYER_BYTES
from particle_sim.wire.markers import SPHERE_LIST, MarkerData, encode_marker_array

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def viewer(ros, out, *extra):
    return ros.start('viewer', '--ros-args', '-p', 'headless:=true', '-p', f'output_dir:={out}',
                     '-p', 'width:=240', '-p', 'height:=160', '-p', 'show_grid:=false', *extra)


def small_sim(ros):
    return ros.start('simulator', '--ros-args', '-p', 'particle_count:=800',
                     '-p', 'step_rate:=30.0', '-p', 'backend:=numpy',
                     '-p', 'lifetime_range:=[15, 45]')


def sphere_list(n, seed=0):
    pts = np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 3))
    return encode_marker_array([MarkerData(ns='hostile', type=SPHERE_LIST, points=pts,
                                           scale=np.full(3, 0.05), color=np.ones(4, np.float32))])


def new_pngs(folder, after):
    return [p for p in pngs(folder) if os.path.getmtime(p) > after]


def test_a_huge_scene_is_refused_and_the_particles_keep_coming(ros, tmp_path):
    small_sim(ros)
    proc = viewer(ros, tmp_path, '-p', 'frame_interval:=0.25')
    client = NodeClient(ros, 'viewer', proc)
    ros.spin_until(lambda: len(pngs(tmp_path)) >= 2 and not has_no_data_caption(
        load(pngs(tmp_path)[-1])), 40, 'live viewer frames')

    pub = ros.node.create_publisher(MarkerArray, 'scene/markers', LATCHED)
    ros.spin_until(lambda: pub.get_subscription_count() >= 1, 20, 'the viewer to match')
    huge = sphere_list(1_000_000)
    assert len(huge) > MAX_LAYER_BYTES
    t0 = time.time()
    pub.publish(huge)
    ros.spin_until(lambda: 'over the viewer\'s cap' in client.log(), 20,
                   'the refusal of the huge scene')
    ros.spin_for(2.0)
    frames = new_pngs(tmp_path, t0)
    assert len(frames) >= 4, frames
    assert not any(has_no_data_caption(load(p)) for p in frames), 'the ROS thread stalled'
    status, values = client.latest()
    assert int(values['rejected_frames[scene/markers]']) >= 1, values
    assert int(values['rejected_frames']) >= 1
    assert client.log().count("over the viewer's cap") == 1

    # One within the caps (5k spheres) is drawn: the frames fill with it.
    before = load(pngs(tmp_path)[-1])
    pub.publish(sphere_list(5000, seed=1))
    ros.spin_until(lambda: client.latest()[1]['layers_built'] not in ('0', '1'), 20,
                   'the 5k-sphere layer to be built')
    ros.spin_for(1.0)
    after = load(pngs(tmp_path)[-1])
    lit = lambda img: int(np.count_nonzero(np.any(img != img[-1, -1], axis=2)))  # noqa: E731
    assert lit(after) > lit(before) + 500
    assert proc.poll() is None


def test_an_unwritable_output_dir_is_one_line_and_exit_2(ros, tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    res = subprocess.run([f'{BIN}/viewer', '--ros-args', '-p', 'headless:=true',
                          '-p', f'output_dir:={blocker}/frames'], env=ros.env(),
                         capture_output=True, text=True, timeout=60)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2, res.stdout + res.stderr
    assert len(err) == 1 and 'output_dir' in err[0] and 'not a directory' in err[0], err
    assert 'Traceback' not in res.stderr


def test_empty_names_are_one_line_and_exit_2(ros, tmp_path):
    for param in ('fixed_frame', 'output_dir', 'background'):
        res = subprocess.run([f'{BIN}/viewer', '--ros-args', '-p', 'headless:=true',
                              '-p', f'output_dir:={tmp_path}', '-p', f"{param}:=''"],
                             env=ros.env(), capture_output=True, text=True, timeout=60)
        err = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(err) == 1, (param, res.stdout + res.stderr)
        assert f'{param} must not be empty' in err[0], err


def test_output_dir_sets_stay_in_the_roots_and_writable(ros, tmp_path):
    out = tmp_path / 'frames'
    proc = viewer(ros, out, '-p', 'frame_interval:=0.3')
    client = NodeClient(ros, 'viewer', proc)
    res = client.set('max_fps', 0.001)  # a window reading its keys every 1000 s
    assert not res.successful and 'max_fps must be 0 (uncapped) or at least 1' in res.reason
    for path in ('/etc/shadow', '/etc/no_such_folder', '/root/.ssh', f'{out}/../../elsewhere'):
        res = client.set('output_dir', path)
        assert not res.successful and 'outside the folders in output_roots' in res.reason, \
            (path, res.reason)
        # Nothing about the file itself: existence, kind or contents.
        for word in ('exist', 'directory', 'permission', 'No such', 'line'):
            assert word not in res.reason.split('(')[0], (path, res.reason)
    (out / 'a_file').parent.mkdir(parents=True, exist_ok=True)
    (out / 'a_file').write_text('x')
    res = client.set('output_dir', str(out / 'a_file' / 'sub'))
    assert not res.successful and 'not a directory' in res.reason, res.reason
    client.set_ok('output_dir', str(out / 'new_sub'))
    ros.spin_until(lambda: pngs(out / 'new_sub'), 20, 'PNGs in the new folder')
    assert client.get('output_dir') == str(out / 'new_sub')


def test_failed_writes_are_warned_once_and_an_empty_run_exits_1(ros, tmp_path):
    out = tmp_path / 'frames'
    proc = viewer(ros, out, '-p', 'frame_interval:=0.5', '-p', 'duration:=6.0')
    client = NodeClient(ros, 'viewer', proc)
    ros.spin_until(lambda: 'headless EGL' in client.log(), 40, 'the viewer to start')
    shutil.rmtree(out)
    out.write_text('the folder is gone')  # every PNG now fails
    ros.spin_until(lambda: proc.poll() is not None, 40, 'the viewer to finish')
    log = client.log()
    assert proc.returncode == 1, log
    warnings = [ln for ln in log.splitlines() if 'writing PNGs to' in ln]
    assert len(warnings) == 1 and 'WARN' in warnings[0], warnings
    assert 'no PNG could be written' in log and 'Traceback' not in log


def test_a_new_frame_interval_counts_from_the_last_png(ros, tmp_path):
    proc = viewer(ros, tmp_path, '-p', 'frame_interval:=3600.0')
    client = NodeClient(ros, 'viewer', proc)
    ros.spin_until(lambda: 'headless EGL' in client.log(), 40, 'the viewer to start')
    ros.spin_for(1.0)
    assert not pngs(tmp_path)
    t0 = time.monotonic()
    client.set_ok('frame_interval', 0.2)
    ros.spin_until(lambda: len(pngs(tmp_path)) >= 3, 10, 'PNGs at the new interval')
    assert time.monotonic() - t0 < 5.0
