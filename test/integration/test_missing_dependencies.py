"""A node whose optional package is missing ends at start-up with one line naming it and the
command that installs it, exit status 2: never a traceback, never an abort at the first frame.
The packages are hidden with test/fixtures/block_imports (a sitecustomize)."""

import os

import pytest

from conftest import FIXTURES

BLOCKER = os.path.join(FIXTURES, 'block_imports')


def start_without(ros, packages, exe, *args, **env):
    path = os.pathsep.join([BLOCKER] + [p for p in [os.environ.get('PYTHONPATH')] if p])
    return ros.start(exe, *args, env=ros.env(BLOCK_IMPORTS=','.join(packages),
                                             PYTHONPATH=path, **env))


def one_line(proc):
    assert proc.wait(60) == 2
    proc.log.seek(0)
    lines = [x for x in proc.log.read().splitlines() if x.strip()]
    assert len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize('exe, packages, args, env, words', [
    ('recorder', ['rosbags'], ['--ros-args', '-p', 'output:=/tmp/never'], {},
     ["recorder: error: the Python package 'rosbags' is not installed",
      'rosdep key python3-rosbags-pip', 'pip install rosbags']),
    ('player', ['rosbags'], ['/tmp/no_bag'], {},
     ["player: error: the Python package 'rosbags' is not installed"]),
    ('viewer', ['PIL'], ['--ros-args', '-p', 'headless:=true'], {},
     ["viewer: error: the Python package 'pillow' is not installed (import PIL, for PNG "
      'frames and screenshots)', 'rosdep key python3-pil']),
    ('viewer', ['glfw'], [], {'DISPLAY': ':98'},
     ["viewer: error: the Python package 'glfw' is not installed (import glfw, for the viewer "
      'window); install it with: pip install glfw (in a ROS workspace: pip install -r '
      'src/particle_sim/requirements-workspace.txt)']),
    ('viewer', ['imgui_bundle'], [], {'DISPLAY': ':98'},
     ["viewer: error: the Python package 'imgui-bundle' is not installed"]),
    ('demo', ['PIL'], ['--headless', 'true', '--duration', '1'], {},
     ["demo: error: the Python package 'pillow' is not installed"]),
    ('simulator', ['rclpy'], [], {},
     ["simulator: error: the ROS 2 package 'rclpy' cannot be imported",
      'source /opt/ros/<distro>/setup.bash']),
])
def test_a_missing_package_is_one_line_at_start_up(ros, exe, packages, args, env, words):
    line = one_line(start_without(ros, packages, exe, *args, **env))
    for w in words:
        assert w in line, line


def test_the_simulator_runs_without_numba(ros):
    """numba is optional: without it the numpy backend steps."""
    proc = start_without(ros, ['numba'], 'simulator', '--ros-args', '-p', 'particle_count:=50')
    ros.spin_until(lambda: 'backend numpy' in ros.logs(), 30, 'the simulator to start')
    assert proc.poll() is None
