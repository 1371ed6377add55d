"""Every executable answers a start-up mistake with one line naming the culprit and status 2.

The real executables, a table of bad arguments, files, names and parameters: the exit status is
2, the output at most 3 lines, never a traceback, and the line names what is wrong. ``--help``
lists every parameter of the node's table without starting ROS.
"""

import os
import subprocess
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import BIN
from curve_animator.params import SPECS as ANIMATOR_SPECS
from particle_sim.ros.player_params import SPECS as PLAYER_SPECS
from particle_sim.ros.recorder_params import SPECS as RECORDER_SPECS
from particle_sim.ros.simulator_params import SPECS as SIMULATOR_SPECS
from particle_sim.ros.viewer_params import SPECS as VIEWER_SPECS

VIEWER = ('-p', 'headless:=true')


def files(tmp):
    """The bad files the table points at."""
    (tmp / 'malformed.yaml').write_text('simulator:\n  ros__parameters: [k1: 1\n')
    (tmp / 'list.yaml').write_text('- simulator\n- k1\n')
    (tmp / 'bad_value.yaml').write_text('simulator:\n  ros__parameters:\n    particle_count: 0\n')
    (tmp / 'mixed.yaml').write_text("simulator:\n  ros__parameters:\n    wind: [1.0, 'a']\n")
    (tmp / 'a_dir').mkdir()
    (tmp / 'bag_out').mkdir()
    (tmp / 'demo.yaml').write_text('simulator:\n  ros__parameters:\n    restitution: 7.0\n')
    os.mkfifo(tmp / 'fifo.yaml')  # a FIFO nobody writes: reading it would block for ever
    with open(tmp / 'huge.yaml', 'wb') as f:
        f.truncate((16 << 20) + 1)  # sparse: over the 16 MiB a params file may have
    # Bags whose files would block or balloon a reader.
    for bag in ('fifo_meta_bag', 'fifo_mcap_bag', 'huge_meta_bag'):
        (tmp / bag).mkdir()
    os.mkfifo(tmp / 'fifo_meta_bag' / 'metadata.yaml')
    (tmp / 'fifo_mcap_bag' / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information: {version: 9, storage_identifier: mcap, '
        'relative_file_paths: [b.mcap]}\n')
    os.mkfifo(tmp / 'fifo_mcap_bag' / 'b.mcap')
    with open(tmp / 'huge_meta_bag' / 'metadata.yaml', 'wb') as f:
        f.truncate((16 << 20) + 1)
    # Curve files whose values or size cannot work.
    row = '1 0 0  0 0 2  1\n'
    (tmp / 'overflow.txt').write_text(row + '1.7e308 0 0  0 0 2  1\n' + row)
    (tmp / 'many_sets.txt').write_text(row * 10_001)
    (tmp / 'curves_dir').mkdir()
    (tmp / 'a_file').write_text('not a folder')


def table(tmp):
    """(executable, arguments, extra environment, words the line must contain)."""
    d = str(tmp)
    pf = ('--ros-args', '--params-file')
    return [
        # the --ros-args themselves (rclpy.init)
        ('simulator', (*pf, f'{d}/missing.yaml'), {}, ('missing.yaml', 'no such file')),
        ('simulator', (*pf, f'{d}/a_dir'), {}, ('a_dir', 'directory')),
        ('simulator', (*pf, f'{d}/malformed.yaml'), {}, ('malformed.yaml', 'YAML', 'line 2')),
        ('simulator', (*pf, f'{d}/list.yaml'), {}, ('list.yaml', 'node names')),
        ('simulator', (*pf, f'{d}/mixed.yaml'), {}, ('mixed.yaml',)),
        ('simulator', (*pf, f'{d}/fifo.yaml'), {}, ('fifo.yaml', 'not a regular file')),
        ('simulator', (*pf, f'{d}/huge.yaml'), {}, ('huge.yaml', 'over the 16 MiB limit')),
        ('simulator', ('--ros-args', '--params-file'), {}, ('--params-file', 'value')),
        ('simulator', ('--ros-args', '--bogus'), {}, ('--bogus',)),
        ('simulator', ('--ros-args', '-r', '__node:=1bad'), {}, ('__node:=1bad', 'number')),
        ('simulator', ('--ros-args', '-r', '__ns:=relative'), {}, ('__ns:=relative',
                                                                   'absolute')),
        ('simulator', ('--ros-args', '-r', '__ns:=/a//b'), {}, ('/a//b',)),
        ('simulator', ('--ros-args', '-r', 'particles/segments:=1bad'), {}, ('1bad', 'topic')),
        ('simulator', ('--ros-args', '-r', 'particles/segments'), {}, ('particles/segments',
                                                                       'FROM:=TO')),
        ('simulator', ('--ros-args', '-p', 'k1'), {}, ('-p k1', 'NAME:=VALUE')),
        ('simulator', ('--ros-args', '-p', 'wind:=[1.0, 2'), {}, ('wind', 'YAML')),
        ('simulator', ('--ros-args', '--log-level', 'loud'), {}, ('--log-level loud',)),
        ('simulator', ('--ros-args', '-e', 'enclave'), {}, ('-e enclave', 'absolute')),
        ('simulator', ('--particle-count', '5'), {}, ('--particle-count', '--ros-args')),
        ('simulator', (), {'ROS_DOMAIN_ID': '999'}, ('ROS_DOMAIN_ID=999',)),
        ('simulator', (), {'ROS_DOMAIN_ID': 'one'}, ('ROS_DOMAIN_ID=one',)),
        # parameters and what the node makes from them
        ('simulator', (*pf, f'{d}/bad_value.yaml'), {}, ('particle_count', '>= 1')),
        ('simulator', ('--ros-args', '-p', 'particle_count:=many'), {}, ('particle_count',
                                                                        'integer')),
        ('simulator', ('--ros-args', '-p', "frame_id:=''"), {}, ('frame_id', 'empty')),
        ('simulator', ('--ros-args', '-p', f"frame_id:={'f' * 5000}"), {},
         ('frame_id', 'at most 4096 characters')),
        ('simulator', ('--ros-args', '-p', 'step_rate:=1e-300'), {}, ('step_rate', '0.1',
                                                                      'paused')),
        ('simulator', ('--ros-args', '-p', 'emitter_position:=[0.0, 1e300, 0.0]'), {},
         ('emitter_position', '1e+09 m')),
        ('simulator', ('--ros-args', '-p', 'wind:=[0.0, 0.0, 1e9]'), {},
         ('wind', 'speed clip')),
        ('simulator', ('--ros-args', '-p', f'obstacles:={[0.0, 0.0, 1.0, 0.1] * 300}'), {},
         ('obstacles', '300 spheres', '256')),
        ('curve_animator', ('--ros-args', '-p', 'rate:=1e-12'), {}, ('rate', '0.1', 'paused')),
        ('curve_animator', ('--ros-args', '-p', 'rate:=5000.0'), {}, ('rate', '1000')),
        ('curve_animator', ('--ros-args', '-p', 'rate:=5e-324'), {}, ('rate', '0.1')),
        ('curve_animator', ('--ros-args', '-p', "frame_id:=''"), {}, ('frame_id', 'empty')),
        ('curve_animator', ('--ros-args', '-p', f'curve_file:={d}/overflow.txt'), {},
         ('overflow.txt:2', 'emitter.x is 1.7e308', '1e+09')),
        ('curve_animator', ('--ros-args', '-p', f'curve_file:={d}/many_sets.txt'), {},
         ('many_sets.txt:10001', 'more than 10000 sets')),
        ('curve_animator', ('--ros-args', '-p', f'curve_file:={d}/curves_dir'), {},
         ('curves_dir', 'not a regular file: a directory')),
        ('curve_animator', ('--ros-args', '-p', 'curve_file:=/no/such.txt'), {},
         ('/no/such.txt',)),
        ('curve_animator', ('--ros-args', '-r', '__node:=a-b'), {}, ('a-b', 'node name')),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'cloud_topics:=[]'), {},
         ('cloud_topics', 'empty')),
        ('viewer', ('--ros-args', *VIEWER, '-p', "segment_topics:=['a b']"), {},
         ('segment_topics', "'a b'")),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'simulator_node:=1bad'), {},
         ('simulator_node', '1bad')),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'animator_node:=/ns/a.b'), {},
         ('animator_node', 'a.b')),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'background:=purple'), {}, ('background',)),
        ('viewer', ('--ros-args', *VIEWER, '-p', "fixed_frame:=''"), {},
         ('fixed_frame', 'empty')),
        ('viewer', ('--ros-args', *VIEWER, '-p', f'output_dir:={d}/a_file/frames'), {},
         ('output_dir', 'a_file', 'not a directory')),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'max_fps:=0.5'), {}, ('max_fps', 'at least 1')),
        ('viewer', ('--ros-args', *VIEWER, '-p', 'width:=100000'), {}, ('width', '8192')),
        ('curve_animator', ('--ros-args', '-p', f'curve_file:={d}/fifo.yaml'), {},
         ('fifo.yaml', 'not a regular file: a FIFO')),
        ('viewer', ('--ros-args', '--params-file', f'{d}/a_dir'), {}, ('a_dir', 'directory')),
        ('recorder', ('--ros-args', '-p', "topics:=['bad topic']", '-p',
                      f'output:={d}/o1'), {}, ('topics', "'bad topic'")),
        ('recorder', ('--ros-args', '-p', 'topics:=[]', '-p', f'output:={d}/o2'), {},
         ('topics', 'empty')),
        ('recorder', ('--ros-args', '-p', f'output:={d}/bag_out'), {}, ('bag_out', 'exists')),
        ('recorder', ('--ros-args', '-p', 'storage:=zip', '-p', f'output:={d}/o3'), {},
         ('storage',)),
        ('recorder', ('--ros-args', '-p', 'flush_period:=0.0', '-p', f'output:={d}/o4'), {},
         ('flush_period', '0.01')),
        ('player', (f'{d}/nothing_here',), {}, ('nothing_here',)),
        ('player', (), {}, ('no bag',)),
        ('player', ('--skip-corrupt',), {}, ('no bag',)),  # its own flag is not refused
        ('player', ('a', 'b'), {}, ("'b'",)),
        ('player', (f'{d}/x', '--ros-args', '-p', "topics:=['1x']"), {}, ('topics', '1x')),
        ('player', ('--ros-args', '--bogus'), {}, ('--bogus',)),
        ('player', (f'{d}/x', '--ros-args', '-p', 'rate:=0.0'), {}, ('rate', '0.01')),
        ('player', (f'{d}/fifo_meta_bag',), {}, ('metadata.yaml', 'not a regular file: a FIFO')),
        ('player', (f'{d}/fifo_mcap_bag',), {}, ('b.mcap', 'not a regular file: a FIFO')),
        ('player', (f'{d}/huge_meta_bag',), {}, ('metadata.yaml', 'over the 16 MiB limit')),
        ('recorder', ('--recover', f'{d}/fifo_mcap_bag'), {}, ('b.mcap', 'a FIFO')),
        ('demo', ('--bogus',), {}, ('--bogus',)),
        ('demo', ('--shards', '0'), {}, ('--shards',)),
        ('demo', ('--params', f'{d}/a_dir'), {}, ('a_dir', 'directory')),
        ('demo', ('--particle-count', 'lots'), {}, ('--particle-count', 'lots')),
        ('demo', ('--discovery-range', 'planet'), {}, ('--discovery-range', 'PLANET')),
        ('demo', ('--curve-file', f'{d}/fifo.yaml'), {}, ('--curve-file', 'a FIFO')),
        ('demo', (), {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'mars'}, ('mars',)),
        # a node the demo starts refuses its parameters: the demo says so in one line
        ('demo', ('--params', f'{d}/demo.yaml', '--out', f'{d}/demo_out', '--duration', '1'),
         {}, ('simulator', 'restitution')),
    ]


def run(exe, args, env, cwd):
    full = dict(os.environ, PYTHONUNBUFFERED='1', **env)
    return subprocess.run([os.path.join(BIN, exe), *args], env=full, capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def test_every_start_up_mistake_is_one_line_naming_it_and_exit_2(ros_domain, tmp_path):
    files(tmp_path)
    cases = table(tmp_path)
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda c: run(c[0], c[1], c[2], tmp_path), cases))
    failures = []
    for (exe, args, env, words), res in zip(cases, results, strict=True):
        out = (res.stdout + res.stderr).strip()
        lines = [x for x in out.splitlines() if x.strip()]
        problems = []
        if res.returncode != 2:
            problems.append(f'exit status {res.returncode}')
        if not lines or len(lines) > 3:
            problems.append(f'{len(lines)} lines')
        if 'Traceback' in out:
            problems.append('a traceback')
        error = next((x for x in lines if x.startswith(f'{exe}: error: ')), '')
        if not error:
            problems.append(f"no '{exe}: error: ' line")
        missing = [w for w in words if w not in error]
        if missing:
            problems.append(f'the line lacks {missing}')
        if problems:
            failures.append(f'{exe} {" ".join(args)} {env or ""}: {", ".join(problems)}\n'
                            + '\n'.join('    | ' + x for x in lines[:12]))
    assert not failures, f'{len(failures)} of {len(cases)} cases:\n' + '\n'.join(failures)


HELP = [('simulator', SIMULATOR_SPECS), ('curve_animator', ANIMATOR_SPECS),
        ('viewer', VIEWER_SPECS), ('recorder', RECORDER_SPECS), ('player', PLAYER_SPECS)]


@pytest.mark.parametrize('exe,specs', HELP, ids=[h[0] for h in HELP])
def test_help_lists_every_parameter_without_starting_ros(exe, specs, tmp_path):
    # An invalid domain id: had rclpy started, the node would refuse it (status 2).
    for flag in ('--help', '-h'):
        res = run(exe, (flag,), {'ROS_DOMAIN_ID': 'not_a_number'}, tmp_path)
        assert res.returncode == 0, res.stdout + res.stderr
        assert res.stdout.startswith(f'usage: {exe}')
        for s in specs:
            entry = next((x for x in res.stdout.splitlines()
                          if x.startswith(f'  {s.name} (')), None)
            assert entry, f'{s.name} missing from {exe} {flag}'
        assert not os.listdir(tmp_path), 'help wrote files'
    rate = next(x for x in run('curve_animator', ('-h',), {}, tmp_path).stdout.splitlines()
                if x.startswith('  rate ('))
    assert 'double' in rate and 'default 60' in rate and '[0.1, 1000] Hz' in rate


def test_demo_help_lists_its_options():
    res = subprocess.run([os.path.join(BIN, 'demo'), '--help'], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 0
    for option in ('--particle-count', '--curve-file', '--headless', '--duration', '--shards',
                   '--params'):
        assert option in res.stdout
