"""The launch logic without ``launch``: the plan (ros/launch_plan.py), argument checks, the
launch file's wrapping (run against stand-ins for launch and launch_ros), and the demo's
commands, which come from the same plan. The real launch runs where launch is installed."""

import importlib.util
import os
import sys
import types

import pytest
import yaml

from conftest import REPO
from particle_sim.nodes import demo
from particle_sim.ros import launch_plan
from particle_sim.ros.launch_plan import LaunchArgumentError, NodePlan, Options, parse, plan
from particle_sim.ros.simulator_params import MAX_PARTICLES
from particle_sim.transport.dds import config_path

LAUNCH = os.path.join(REPO, 'launch', 'particles_launch.py')
ARGS = {'curve_file', 'particle_count', 'headless', 'use_viewer', 'shards', 'discovery_range'}
RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
SHARED = ['setpoints/emitter', 'setpoints/attractor', 'setpoints/mass', 'setpoints/ejection',
          'scene/markers']


def by_label(nodes):
    return {n.label: n for n in nodes}


def test_one_shard_is_three_plain_nodes_with_the_params_files_values():
    nodes = plan(parse({}), {'DISPLAY': ':0'})
    assert [(n.executable, n.name, n.namespace) for n in nodes] == [
        ('simulator', 'simulator', ''), ('curve_animator', 'curve_animator', ''),
        ('viewer', 'viewer', '')]
    sim, anim, viewer = nodes
    assert sim.parameters == {} and sim.remappings == () and anim.parameters == {}
    assert viewer.parameters == {'headless': False}  # a display: the window


def test_shards_get_namespaces_seeds_global_setpoints_and_all_the_particles():
    nodes = by_label(plan(parse({'shards': '3', 'particle_count': '100001'}), {}))
    assert sorted(nodes) == ['curve_animator', 'simulator0', 'simulator1', 'simulator2',
                             'viewer']
    sims = [nodes[f'simulator{i}'] for i in range(3)]
    assert [s.namespace for s in sims] == ['shard0', 'shard1', 'shard2']
    assert [s.parameters['seed'] for s in sims] == [1000, 1001, 1002]
    counts = [s.parameters['particle_count'] for s in sims]
    assert sum(counts) == 100001 and max(counts) - min(counts) <= 1
    for s in sims:
        assert dict(s.remappings) == {t: '/' + t for t in SHARED}
    v = nodes['viewer'].parameters
    assert v['cloud_topics'] == [f'/shard{i}/particles/cloud' for i in range(3)]
    assert 'segment_topics' not in v  # the viewer draws the clouds
    assert v['simulator_node'] == '/shard0/simulator'
    assert v['headless'] is True  # no display in this environment dict


@pytest.mark.parametrize('headless, env, want', [
    ('auto', {}, True), ('auto', {'WAYLAND_DISPLAY': 'wayland-0'}, False),
    ('true', {'DISPLAY': ':0'}, True), ('False', {}, False), ('0', {}, False)])
def test_headless_auto_follows_the_display(headless, env, want):
    viewer = by_label(plan(parse({'headless': headless}), env))['viewer']
    assert viewer.parameters['headless'] is want


def test_no_viewer_and_a_curve_file_by_bare_name():
    nodes = by_label(plan(parse({'use_viewer': 'false', 'curve_file': 'orbit.txt'}), {}))
    assert sorted(nodes) == ['curve_animator', 'simulator']
    assert nodes['curve_animator'].parameters == {
        'curve_file': os.path.abspath(config_path('curves', 'orbit.txt'))}


@pytest.mark.parametrize('args, line', [
    ({'shards': '0'}, 'shards:=0: must be a whole number from 1 to 64'),
    ({'shards': 'abc'}, 'shards:=abc: must be a whole number from 1 to 64'),
    ({'shards': '2.5'}, 'shards:=2.5: must be a whole number from 1 to 64'),
    ({'shards': '65'}, 'shards:=65: must be a whole number from 1 to 64'),
    ({'particle_count': '0'}, f'particle_count:=0: must be a whole number from 1 to '
     f'{MAX_PARTICLES}'),
    ({'particle_count': '-5'}, f'particle_count:=-5: must be a whole number from 1 to '
     f'{MAX_PARTICLES}'),
    ({'particle_count': 'many'}, f'particle_count:=many: must be a whole number from 1 to '
     f'{MAX_PARTICLES}'),
    ({'particle_count': '1', 'shards': '2'},
     'particle_count:=1: fewer particles than shards:=2 (each simulator needs at least one)'),
    ({'headless': 'maybe'}, 'headless:=maybe: must be true or false or auto'),
    ({'use_viewer': 'auto'}, 'use_viewer:=auto: must be true or false'),
    ({'curve_file': 'no_such_curve.txt'}, 'curve_file:=no_such_curve.txt: no such file '
     '(installed curves: emitter_only.txt, lively.txt, mass_pulse.txt, orbit.txt)'),
])
def test_every_bad_argument_is_one_line_naming_it(args, line):
    with pytest.raises(LaunchArgumentError) as e:
        parse(args)
    assert str(e.value) == line


def test_several_bad_arguments_give_one_line_each_and_a_bad_curve_its_file_line(tmp_path):
    with pytest.raises(LaunchArgumentError) as e:
        parse({'shards': '0', 'headless': 'x', 'use_viewer': 'y'})
    assert str(e.value).split('\n') == [
        'headless:=x: must be true or false or auto', 'use_viewer:=y: must be true or false',
        'shards:=0: must be a whole number from 1 to 64']
    bad = tmp_path / 'bad.txt'
    bad.write_text('1 2 3 4 5 6 1\n1 2 3 4 5 6\n')
    with pytest.raises(LaunchArgumentError) as e:
        parse({'curve_file': str(bad)})
    assert str(e.value).startswith(f'curve_file:={bad}: {bad}:2: ')


@pytest.mark.parametrize('given, environ, want', [
    ({}, {}, 'LOCALHOST'),                                    # this machine unless asked
    ({}, {RANGE: 'SUBNET'}, 'SUBNET'),                        # the user's variable
    ({'discovery_range': 'subnet'}, {}, 'SUBNET'),            # the launch argument
    ({'discovery_range': 'OFF'}, {RANGE: 'SUBNET'}, 'OFF'),   # the argument wins
])
def test_every_node_gets_localhost_discovery_unless_asked(given, environ, want):
    assert launch_plan.environment(parse(given), environ) == {RANGE: want}


def test_a_bad_discovery_range_is_one_line():
    with pytest.raises(LaunchArgumentError) as e:
        parse({'discovery_range': 'everywhere'})
    assert str(e.value) == ('discovery_range:=EVERYWHERE: must be one of LOCALHOST, SUBNET, '
                            'OFF, SYSTEM_DEFAULT')
    with pytest.raises(ValueError, match='ROS_AUTOMATIC_DISCOVERY_RANGE .MARS. is not one'):
        launch_plan.environment(parse({}), {RANGE: 'MARS'})


def test_whole_numbers_take_the_usual_spellings():
    assert parse({'particle_count': '1e5'}).particle_count == 100000
    assert parse({'particle_count': '100_000', 'shards': ' 2 '}).shards == 2


def test_ros_args_parse_back_to_the_planned_values():
    """What the demo puts after --ros-args, read back the way rcl reads a -p override."""
    node = NodePlan('viewer', 'viewer', 'viewer', namespace='shard1', parameters={
        'headless': True, 'duration': 10.0, 'width': 640, 'output_dir': '/tmp/a b',
        'background': '#0b0f17', 'frame_id': '', 'simulator_node': '/shard0/simulator',
        'segment_topics': ['/shard0/particles/segments', 'true', '1.5']},
        remappings=(('scene/markers', '/scene/markers'),))
    args = node.ros_args()
    assert args[:2] == ['-r', '__ns:=/shard1'] and args[-2:] == ['-r',
                                                                 'scene/markers:=/scene/markers']
    values = {}
    for flag, item in zip(args[::2], args[1::2]):
        if flag == '-p':
            name, text = item.split(':=', 1)
            values[name] = yaml.safe_load(text)
    assert values == node.parameters


def test_the_demo_starts_exactly_the_planned_processes():
    args = demo.parse_args(['--shards', '2', '--particle-count', '1001', '--headless', 'true',
                            '--duration', '5', '--out', '/tmp/o'], {})
    cmds = dict(demo.node_commands(args, '/x/bin'))
    nodes = by_label(plan(Options(particle_count=1001, headless=True, shards=2), {}))
    assert sorted(cmds) == sorted(nodes)
    for label, node in nodes.items():
        argv = cmds[label]
        assert argv[:4] == [f'/x/bin/{node.executable}', '--ros-args', '--params-file',
                            args.params]
        assert argv[4:4 + len(node.ros_args())] == node.ros_args()
    assert cmds['viewer'][-6:] == ['-p', 'output_dir:=/tmp/o/frames', '-p', 'duration:=5.0',
                                   '-p', 'frame_interval:=0.2']


@pytest.mark.parametrize('argv, line', [
    (['--shards', '0'], '--shards 0: must be a whole number from 1 to 64'),
    (['--particle-count', '0'], f'--particle-count 0: must be a whole number from 1 to '
     f'{MAX_PARTICLES}'),
    (['--curve-file', 'nope.txt'], '--curve-file nope.txt: no such file'),
])
def test_the_demo_refuses_the_same_values_in_its_own_spelling(argv, line, capsys):
    with pytest.raises(SystemExit) as e:
        demo.parse_args(argv, {})
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f'demo: error: {line}')


# --- the launch file, with stand-ins for launch and launch_ros ---------------------------------

class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):
        return context[self.name]


def _stand_ins(monkeypatch):
    """Modules named launch, launch.actions, ... that record what the launch file builds."""
    mods = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros', 'launch_ros.actions')}
    mods['launch'].LaunchDescription = _Recorded
    mods['launch.actions'].DeclareLaunchArgument = type('DeclareLaunchArgument', (_Recorded,),
                                                        {})
    mods['launch.actions'].OpaqueFunction = type('OpaqueFunction', (_Recorded,), {})
    mods['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    mods['launch_ros.actions'].Node = type('Node', (_Recorded,), {})
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    import ament_index_python.packages as packages

    monkeypatch.setattr(packages, 'get_package_share_directory', lambda pkg: '/share/' + pkg)


def _load_launch_file():
    spec = importlib.util.spec_from_file_location('particles_launch_under_test', LAUNCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _launch(monkeypatch, **given):
    """(declared arguments {name: default}, Node actions' kwargs) for ``ros2 launch ...
    name:=value`` with ``given``."""
    _stand_ins(monkeypatch)
    ld = _load_launch_file().generate_launch_description()
    (entities,) = ld.args
    declared = {e.args[0]: e.kwargs['default_value'] for e in entities
                if type(e).__name__ == 'DeclareLaunchArgument'}
    (opaque,) = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    context = dict(declared, **given)
    actions = opaque.kwargs['function'](context, *opaque.kwargs['args'])
    return declared, [a.kwargs for a in actions]


def test_the_launch_file_declares_the_plans_arguments_and_wraps_each_planned_node(monkeypatch):
    monkeypatch.delenv('DISPLAY', raising=False)
    monkeypatch.delenv('WAYLAND_DISPLAY', raising=False)
    monkeypatch.delenv(RANGE, raising=False)
    declared, nodes = _launch(monkeypatch, shards='2', particle_count='5000')
    assert declared == {name: default for name, default, _ in launch_plan.ARGUMENTS}
    assert set(declared) == ARGS
    planned = plan(Options(particle_count=5000, shards=2), {})
    assert len(nodes) == len(planned) == 4
    for kw, n in zip(nodes, planned):
        assert kw == dict(package='particle_sim', executable=n.executable, name=n.name,
                          namespace=n.namespace,
                          parameters=['/share/particle_sim/config/params.yaml', n.parameters],
                          remappings=list(n.remappings),
                          additional_env={RANGE: 'LOCALHOST'}, output='screen')
    assert nodes[-1]['parameters'][1]['headless'] is True  # auto, and no display here
    # Multi-host on request, by the argument or by the variable.
    _, nodes = _launch(monkeypatch, discovery_range='SUBNET')
    assert {kw['additional_env'][RANGE] for kw in nodes} == {'SUBNET'}
    monkeypatch.setenv(RANGE, 'SUBNET')
    _, nodes = _launch(monkeypatch)
    assert {kw['additional_env'][RANGE] for kw in nodes} == {'SUBNET'}


def test_the_launch_file_stops_on_a_bad_argument_with_its_line(monkeypatch):
    with pytest.raises(LaunchArgumentError, match=r'^shards:=0: must be a whole number'):
        _launch(monkeypatch, shards='0')


def _real_launch_installed():
    """launch_ros importable, and ``launch`` a real package (the repo's launch/ folder is a
    namespace package when the tests run from the repository root)."""
    for name in ('launch', 'launch_ros'):
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin in (None, 'namespace'):
            return False
    return True


@pytest.mark.skipif(not _real_launch_installed(),
                    reason='launch and launch_ros are not installable here (no ROS install)')
def test_launch_description_with_launch_installed():
    from launch import LaunchContext

    mod = _load_launch_file()
    ld = mod.generate_launch_description()
    assert {a.name for a in ld.get_launch_arguments()} == ARGS
    context = LaunchContext()
    for a in ld.get_launch_arguments():
        a.visit(context)
    context.launch_configurations['shards'] = '2'
    opaque = ld.entities[-1]
    nodes = opaque.execute(context)
    assert [n.node_executable for n in nodes] == ['simulator', 'simulator', 'curve_animator',
                                                  'viewer']


def test_rviz_config_shows_the_cloud_and_the_marker_topics_in_map():
    cfg = yaml.safe_load(open(os.path.join(REPO, 'config', 'particles.rviz')))
    vm = cfg['Visualization Manager']
    assert vm['Global Options']['Fixed Frame'] == 'map'
    displays = vm['Displays']
    topics = {d['Topic']['Value']: (d['Topic']['Durability Policy'], d['Enabled'])
              for d in displays if d['Class'] == 'rviz_default_plugins/MarkerArray'}
    assert topics == {'/particles/segments': ('Volatile', False),
                      '/scene/markers': ('Transient Local', True),
                      '/curve/markers': ('Transient Local', True)}
    (cloud,) = [d for d in displays if d['Class'] == 'rviz_default_plugins/PointCloud2']
    assert cloud['Topic']['Value'] == '/particles/cloud' and cloud['Enabled']
    assert cloud['Color Transformer'] == 'RGB8'  # the packed rgb field, as RViz reads it


def test_params_file_has_a_section_per_node_with_comments():
    path = os.path.join(REPO, 'config', 'params.yaml')
    cfg = yaml.safe_load(open(path))
    for node in ('simulator', 'curve_animator', 'viewer'):
        assert cfg['/**/' + node]['ros__parameters'], node
    # every parameter line carries a comment (on it or on the line above)
    lines = open(path).read().splitlines()
    for i, line in enumerate(lines):
        s = line.strip()
        if s and not s.startswith('#') and ':' in s and not s.endswith(':') \
                and 'ros__parameters' not in s:
            assert '#' in s or lines[i - 1].strip().startswith('#') or \
                '#' in lines[i - 1], f'params.yaml:{i + 1} has no comment: {s}'
