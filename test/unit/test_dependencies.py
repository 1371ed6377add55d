"""Every import of the installed package is declared: an AST walk over particle_sim/,
curve_animator/ and the launch file finds each third-party module, and each must come from a
``package.xml`` key (rosdep) or from requirements-workspace.txt (what rosdep has no key for).
The other way round, every Python key and every workspace requirement must be imported
(message packages may be declared ahead of their first import). The tests and benchmarks get
the same check against the test keys and requirements-dev.txt."""

import ast
import os
import re
import sys
import xml.etree.ElementTree as ET

from conftest import REPO
from particle_sim.ros.deps import PACKAGES, is_ros

INSTALLED = ('particle_sim', 'curve_animator', 'launch/particles_launch.py')
CHECKED_TOO = ('test', 'benchmarks')
FIRST_PARTY = {'particle_sim', 'curve_animator', 'benchmarks', 'conftest', 'fixtures'}
NEWER_STDLIB = {'compression'}  # Python 3.14's compression.zstd, tried before backports.zstd
# Test-only modules: (pip name, rosdep key or None); the keys are in rosdep/python.yaml.
TEST_PACKAGES = {'pytest': ('pytest', 'python3-pytest'),
                 'hypothesis': ('hypothesis', 'python3-hypothesis'),
                 'mcap': ('mcap', None)}


def imports(*roots):
    """{top-level third-party module: [file:line, ...]} of every import under ``roots``."""
    out = {}
    for root in roots:
        top = os.path.join(REPO, root)
        files = [top] if top.endswith('.py') else [
            os.path.join(d, f) for d, _, fs in os.walk(top) for f in fs if f.endswith('.py')]
        for path in files:
            for node in ast.walk(ast.parse(open(path).read(), path)):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and not node.level:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    first = name.split('.')[0]
                    if first in sys.stdlib_module_names or first in NEWER_STDLIB \
                            or first in FIRST_PARTY or first.startswith('test_'):
                        continue
                    out.setdefault(first, []).append(
                        f'{os.path.relpath(path, REPO)}:{node.lineno}')
    return out


def keys(*tags):
    root = ET.parse(os.path.join(REPO, 'package.xml')).getroot()
    return {e.text.strip() for tag in tags for e in root.findall(tag)}


def requirements(name):
    """Normalised distribution names in a requirements file (``-r`` lines not followed)."""
    out = set()
    for line in open(os.path.join(REPO, name)):
        line = line.split('#', 1)[0].strip()
        if line and not line.startswith('-'):
            out.add(normal(re.split(r'[\s<>=!~;\[]', line, maxsplit=1)[0]))
    return out


def normal(dist):
    return re.sub(r'[-_.]+', '-', dist).lower()


def uncovered(found, table, ros_keys, python_keys, pip_names):
    """Sentences for every module in ``found`` that no key or requirement covers."""
    out = []
    for module, where in sorted(found.items()):
        if is_ros(module):
            if module not in ros_keys:
                out.append(f'{module} ({where[0]}) is a ROS package missing from package.xml')
        elif module not in table:
            out.append(f'{module} ({where[0]}) is in no table: add it to particle_sim/ros/'
                       'deps.py PACKAGES with its rosdep key')
        else:
            pip, key = table[module]
            if key is not None and key not in python_keys:
                out.append(f'{module} ({where[0]}): package.xml lacks the key {key}')
            if key is None and normal(pip) not in pip_names:
                out.append(f'{module} ({where[0]}): {pip} has no rosdep key and is in no '
                           'requirements file')
    return out


def test_every_import_of_the_installed_package_is_declared():
    found = imports(*INSTALLED)
    assert {'numpy', 'rclpy', 'rosbags', 'glfw', 'PIL', 'launch_ros'} <= set(found)
    exec_keys = keys('exec_depend', 'depend')
    problems = uncovered(found, PACKAGES, exec_keys, exec_keys,
                         requirements('requirements-workspace.txt'))
    assert problems == []


def test_every_declared_python_key_and_workspace_requirement_is_imported():
    found = imports(*INSTALLED)
    exec_keys = keys('exec_depend', 'depend')
    python_keys = {k for k in exec_keys if k.startswith('python3-')}
    used_keys = {PACKAGES[m][1] for m in found if m in PACKAGES}
    assert python_keys - used_keys == set(), 'declared, never imported'
    used_pip = {normal(PACKAGES[m][0]) for m in found if m in PACKAGES}
    assert requirements('requirements-workspace.txt') - used_pip == set(), \
        'in requirements-workspace.txt, never imported'
    # ROS packages: each imported one is declared (message packages may come first, and the
    # CLI packages are there for ros2 launch / ros2 run, not to be imported)
    ros_imported = {m for m in found if is_ros(m)}
    assert ros_imported <= exec_keys
    assert {'launch', 'launch_ros', 'ros2launch'} <= exec_keys


def test_tests_and_benchmarks_import_only_declared_packages():
    found = imports(*CHECKED_TOO)
    table = dict(PACKAGES, **TEST_PACKAGES)
    all_keys = keys('exec_depend', 'depend', 'test_depend')
    pip = requirements('requirements-workspace.txt') | requirements('requirements-dev.txt')
    assert uncovered(found, table, all_keys, all_keys, pip) == []


def test_the_pip_path_installs_what_the_keys_stand_for():
    """requirements-pip.txt (the wheels' path) carries every package a key stands for."""
    pip = requirements('requirements-pip.txt') | requirements('requirements-workspace.txt')
    assert {normal(p) for p, _ in PACKAGES.values()} <= pip


def test_the_check_catches_an_undeclared_import_and_a_missing_key(tmp_path):
    found = {'scipy': ['x.py:1'], 'PIL': ['y.py:2'], 'glfw': ['z.py:3'],
             'nav_msgs': ['w.py:4']}
    problems = uncovered(found, PACKAGES, {'rclpy'}, set(), set())
    assert problems == [
        'PIL (y.py:2): package.xml lacks the key python3-pil',
        'glfw (z.py:3): glfw has no rosdep key and is in no requirements file',
        'nav_msgs (w.py:4) is a ROS package missing from package.xml',
        'scipy (x.py:1) is in no table: add it to particle_sim/ros/deps.py PACKAGES with its '
        'rosdep key']


def ros_wheels(name):
    """{package: version} of the ROS wheels a requirements file pins (ros-<distro>-<pkg>)."""
    out = {}
    for line in open(os.path.join(REPO, name)):
        m = re.match(r'ros-(?:jazzy|kilted)-([a-z0-9-]+)(?:\[[^\]]*\])?==(\S+)', line.strip())
        if m:
            out[m.group(1)] = m.group(2)
    return out


def test_both_distros_pin_the_same_ros_packages_and_every_imported_one():
    jazzy, kilted = ros_wheels('requirements-jazzy.txt'), ros_wheels('requirements-kilted.txt')
    assert set(jazzy) == set(kilted)
    # each ROS package the nodes import comes from a pinned wheel, or with rclpy itself
    with_rclpy = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'ament_index_python'}
    imported = {m for m in imports(*INSTALLED) if is_ros(m)} - {'launch', 'launch_ros'}
    assert {m for m in imported - with_rclpy if m.replace('_', '-') not in jazzy} == set()
