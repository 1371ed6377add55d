"""The ROS workspace path: colcon build lays out what ``ros2 run`` and ``ros2 launch`` need."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from conftest import REPO

EXECUTABLES = ['simulator', 'curve_animator', 'viewer', 'demo', 'recorder', 'player']
COLCON = os.path.join(os.path.dirname(sys.executable), 'colcon')


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(os.path.join(REPO, 'package.xml')).getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'particle_sim'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    for key in ('rclpy', 'std_msgs', 'geometry_msgs', 'visualization_msgs', 'diagnostic_msgs',
                'rcl_interfaces', 'python3-numpy', 'python3-opengl'):
        assert key in deps, key
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    if not os.path.exists(COLCON):
        pytest.skip('colcon is not installed in this environment')
    base = tmp_path_factory.mktemp('ws')
    src = base / 'src' / 'particle_sim'
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', 'out', '*.egg-info', '__pycache__',
        '.pytest_cache', '.hypothesis', '.ruff_cache', '.mypy_cache'))
    # what running the launch file from the source tree leaves behind; colcon must not copy it
    (src / 'launch' / '__pycache__').mkdir()
    (src / 'launch' / '__pycache__' / 'particles_launch.cpython-311.pyc').write_bytes(b'')
    r = subprocess.run([COLCON, 'build', '--base-paths', 'src'], cwd=base,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return base / 'install'


def test_colcon_lays_out_executables_index_and_share(colcon_install):
    prefix = colcon_install / 'particle_sim'
    for exe in EXECUTABLES:
        path = prefix / 'lib' / 'particle_sim' / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (prefix / 'share/ament_index/resource_index/packages/particle_sim').is_file()
    assert (prefix / 'share/particle_sim/package.xml').is_file()
    for rel in os.listdir(os.path.join(REPO, 'config')):
        src = os.path.join(REPO, 'config', rel)
        if os.path.isfile(src):
            assert (prefix / 'share/particle_sim/config' / rel).is_file(), rel
    launch_files = sorted(f for f in os.listdir(os.path.join(REPO, 'launch'))
                          if f.endswith('.py'))
    assert launch_files == ['particles_launch.py']
    assert sorted(os.listdir(prefix / 'share/particle_sim/launch')) == launch_files


def test_ros2_run_resolution_finds_the_installed_node(colcon_install):
    # What `ros2 run particle_sim simulator` does: ament index -> prefix -> lib/<pkg>/<exe>.
    script = (
        'source install/setup.bash && python - <<"EOF"\n'
        'import os\n'
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        'prefix = get_package_prefix("particle_sim")\n'
        'print(os.path.join(prefix, "lib", "particle_sim", "simulator"))\n'
        'print(get_package_share_directory("particle_sim"))\n'
        'import particle_sim.transport.dds as d\n'
        'print(d.profile_path())\n'
        'EOF\n')
    env = dict(os.environ)
    env['PATH'] = os.path.dirname(sys.executable) + os.pathsep + env['PATH']
    r = subprocess.run(['bash', '-c', script], cwd=colcon_install.parent, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    exe, share, profile = r.stdout.split()
    assert exe == str(colcon_install / 'particle_sim/lib/particle_sim/simulator')
    assert share == str(colcon_install / 'particle_sim/share/particle_sim')
    # the installed copy finds its config in share/, not in the source tree
    assert profile == os.path.join(share, 'config', 'fastdds_profile.xml')
