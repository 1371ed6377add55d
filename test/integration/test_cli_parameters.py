"""The simulator's parameters through the parameter services, exactly as the ``ros2`` CLI
sends them: ``ros2 param set`` guesses a type from the text (``10`` INTEGER, ``[1, 1]``
INTEGER_ARRAY, ``[]`` BOOL_ARRAY, ``1e-3`` STRING) and sends one parameter per call;
``ros2 param dump`` writes every value as YAML and ``ros2 param load`` reads it back through
the same guess, one parameter at a time. :class:`Cli` does what those verbs do (ros2param's
code, minus the argument parsing), since the CLI itself is not installable here."""

import os

import numpy as np
import pytest
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.parameter import get_parameter_value, parameter_dict_from_yaml_file
from rclpy.parameter import parameter_value_to_python as value_of
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from conftest import REPO
from particle_sim.wire.markers import decode_marker_array

PARAMS = os.path.join(REPO, 'config', 'params.yaml')
READ_ONLY = {'seed', 'backend', 'start_type_description_service'}
FOUR_SPHERES = [-1.2, 0.0, 1.6, 0.55, 0.8, 1.0, 1.0, 0.45, 0.6, -1.1, 1.9, 0.4,
                2.8, 0.2, 1.0, 0.5]


class Cli:
    """``ros2 param set / get / describe / dump / load`` against one node, over its services."""

    def __init__(self, ros, node='/simulator'):
        self.ros, self.node = ros, node
        self.clients = {srv: ros.node.create_client(srv, f'{node}/{name}') for srv, name in (
            (SetParameters, 'set_parameters'), (GetParameters, 'get_parameters'),
            (ListParameters, 'list_parameters'), (DescribeParameters, 'describe_parameters'))}

    def _call(self, srv, request):
        cli = self.clients[srv]
        self.ros.spin_until(cli.service_is_ready, 20, f'{cli.srv_name}')
        future = cli.call_async(request)
        self.ros.spin_until(future.done, 10, f'a reply from {cli.srv_name}')
        return future.result()

    def set(self, name, text):
        """``ros2 param set NODE name TEXT``: (successful, reason)."""
        msg = ParameterMsg(name=name, value=get_parameter_value(text))
        (r,) = self._call(SetParameters, SetParameters.Request(parameters=[msg])).results
        return r.successful, r.reason

    def get(self, name):
        (value,) = self._call(GetParameters, GetParameters.Request(names=[name])).values
        return value

    def value(self, name):
        v = value_of(self.get(name))
        return list(v) if hasattr(v, '__len__') and not isinstance(v, str) else v

    def describe(self, name):
        req = DescribeParameters.Request(names=[name])
        (d,) = self._call(DescribeParameters, req).descriptors
        return d

    def dump(self, path):
        """``ros2 param dump NODE > path``."""
        names = sorted(self._call(ListParameters, ListParameters.Request()).result.names)
        values = {name: value_of(self.get(name)) for name in names}
        values = {k: list(v) if hasattr(v, 'tolist') else v for k, v in values.items()}
        with open(path, 'w') as f:
            yaml.dump({self.node: {'ros__parameters': values}}, f, default_flow_style=False)
        return values

    def load(self, path):
        """``ros2 param load NODE path`` (rclpy's AsyncParameterClient.load_parameter_file, a
        SetParameters call, which the node serves one parameter at a time):
        {name: (successful, reason)}."""
        params = parameter_dict_from_yaml_file(str(path), target_nodes=[self.node])
        client = AsyncParameterClient(self.ros.node, self.node)
        assert client.wait_for_services(20.0)
        future = client.load_parameter_file(str(path))
        self.ros.spin_until(future.done, 10, 'the load to be answered')
        results = future.result().results
        assert len(results) == len(params)
        return {name: (r.successful, r.reason) for name, r in zip(params, results)}


@pytest.fixture
def sim(ros):
    ros.start('simulator', '--ros-args', '--params-file', PARAMS, '-p', 'particle_count:=300',
              '-p', 'step_rate:=30.0', '-p', 'backend:=numpy')
    scenes = []
    ros.node.create_subscription(
        MarkerArray, 'scene/markers', scenes.append,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL), raw=True)
    cli = Cli(ros)
    cli.scenes = scenes
    return cli


def spheres_drawn(ros, cli, count):
    """The obstacle markers of the newest scene once it shows ``count`` of them."""
    def drawn():
        if cli.scenes:
            obs = [m for m in decode_marker_array(cli.scenes[-1]) if m.ns == 'obstacles']
            if len(obs) == count:
                return (obs,)  # truthy even when there are none
        return None

    (obs,) = ros.spin_until(drawn, 15, f'scene/markers with {count} obstacles')
    return obs


def flow(values):
    """How a user types a list on the command line."""
    return '[' + ', '.join(f'{v:g}' for v in values) + ']'


def test_the_cli_adds_removes_and_clears_spheres_and_sets_integers_for_doubles(ros, sim):
    assert sim.value('obstacles') == FOUR_SPHERES
    spheres_drawn(ros, sim, 4)
    # add one: '[..., 0, 0, 1, 1]' mixes ints and floats, so the CLI sends it as a STRING
    text = flow(FOUR_SPHERES + [0, 0, 1, 1])
    assert get_parameter_value(text).type == ParameterType.PARAMETER_STRING
    assert sim.set('obstacles', text) == (True, '')
    assert sim.get('obstacles').type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert sim.value('obstacles') == FOUR_SPHERES + [0.0, 0.0, 1.0, 1.0]
    obs = spheres_drawn(ros, sim, 5)
    np.testing.assert_allclose(obs[4].position, [0, 0, 1])
    np.testing.assert_allclose(obs[4].scale, [2, 2, 2])
    # remove the first: floats only, a DOUBLE_ARRAY
    assert sim.set('obstacles', str(FOUR_SPHERES[4:])) == (True, '')
    assert sim.value('obstacles') == FOUR_SPHERES[4:]
    spheres_drawn(ros, sim, 3)
    # all integers: an INTEGER_ARRAY
    assert get_parameter_value('[1, 1, 1, 1]').type == ParameterType.PARAMETER_INTEGER_ARRAY
    assert sim.set('obstacles', '[1, 1, 1, 1]') == (True, '')
    assert sim.value('obstacles') == [1.0, 1.0, 1.0, 1.0]
    (one,) = spheres_drawn(ros, sim, 1)
    np.testing.assert_allclose(one.position, [1, 1, 1])
    # a half sphere is refused with the reason, and the one sphere stays
    ok, why = sim.set('obstacles', '[1, 1, 1]')
    assert not ok and why.startswith('obstacles must hold 4 values per sphere'), why
    assert sim.value('obstacles') == [1.0, 1.0, 1.0, 1.0]
    # clear them all: '[]' arrives as a BOOL_ARRAY
    assert get_parameter_value('[]').type == ParameterType.PARAMETER_BOOL_ARRAY
    assert sim.set('obstacles', '[]') == (True, '')
    assert sim.get('obstacles').type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert sim.value('obstacles') == []
    spheres_drawn(ros, sim, 0)

    # integers where doubles are expected, and a float YAML reads as a string
    assert sim.set('k1', '10') == (True, '')
    assert sim.get('k1').type == ParameterType.PARAMETER_DOUBLE and sim.value('k1') == 10.0
    assert sim.set('dt', '1e-3') == (True, '') and sim.value('dt') == 0.001
    assert sim.set('wind', '[1, 0, 0]') == (True, '') and sim.value('wind') == [1.0, 0.0, 0.0]
    assert sim.set('lifetime_range', '[10, 50]') == (True, '')
    assert sim.value('lifetime_range') == [10, 50]
    ok, why = sim.set('lifetime_range', '[50, 10]')
    assert not ok and 'min <= max' in why
    # still refused: out of range, or no spelling of a number at all
    ok, why = sim.set('k1', '-1')
    assert not ok and 'k1' in why
    ok, why = sim.set('k1', 'strong')
    assert not ok and 'type' in why
    assert sim.value('k1') == 10.0


def test_describe_still_shows_the_declared_types_ranges_and_rules(sim):
    k1 = sim.describe('k1')
    assert k1.type == ParameterType.PARAMETER_DOUBLE
    assert k1.description.startswith('Attractor strength')
    assert (k1.floating_point_range[0].from_value, k1.floating_point_range[0].to_value) == (
        0.0, 1e6)
    obstacles = sim.describe('obstacles')
    assert obstacles.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert 'x, y, z, radius' in obstacles.description
    assert 'radius > 0' in obstacles.additional_constraints
    lifetime = sim.describe('lifetime_range')
    assert lifetime.type == ParameterType.PARAMETER_INTEGER_ARRAY
    assert 'min <= max' in lifetime.additional_constraints
    assert sim.describe('seed').read_only


def test_any_earlier_dump_loads_back_one_parameter_at_a_time(ros, sim, tmp_path):
    first = sim.dump(tmp_path / 'first.yaml')
    assert first['obstacles'] == FOUR_SPHERES and first['lifetime_range'] == [120, 480]
    # another state: one sphere, a shorter lifetime range, a tiny dt (dumped as 1.0e-05,
    # which the load's type guess reads back as a string)
    for name, text in (('obstacles', '[0.5, 0.5, 1.0, 0.25]'), ('lifetime_range', '[10, 50]'),
                       ('dt', '0.00001'), ('k1', '2.0')):
        assert sim.set(name, text) == (True, ''), name
    second = sim.dump(tmp_path / 'second.yaml')
    assert 'dt: 1.0e-05' in (tmp_path / 'second.yaml').read_text()
    assert sim.set('obstacles', '[]') == (True, '')
    sim.dump(tmp_path / 'none.yaml')
    assert 'obstacles: []' in (tmp_path / 'none.yaml').read_text()

    # back to the first: more spheres, and a lifetime range whose max is set before its min
    results = sim.load(tmp_path / 'first.yaml')
    refused = {name for name, (ok, _) in results.items() if not ok}
    assert refused == READ_ONLY, results  # rclpy refuses any set of a read-only parameter
    assert all('read-only' in results[name][1] for name in refused)
    for name in ('obstacles', 'lifetime_range', 'dt', 'k1', 'wind', 'collision_detection'):
        assert sim.value(name) == first[name], name
    spheres_drawn(ros, sim, 4)
    # the second, then the one without spheres
    results = sim.load(tmp_path / 'second.yaml')
    assert {n for n, (ok, _) in results.items() if not ok} == READ_ONLY, results
    for name in ('obstacles', 'lifetime_range', 'dt', 'k1'):
        assert sim.value(name) == second[name], name
    spheres_drawn(ros, sim, 1)
    results = sim.load(tmp_path / 'none.yaml')
    assert results['obstacles'] == (True, '') and sim.value('obstacles') == []
    spheres_drawn(ros, sim, 0)


def test_start_up_overrides_take_the_same_spellings(ros, tmp_path):
    params = tmp_path / 'mine.yaml'
    params.write_text('/**/simulator:\n  ros__parameters:\n    k1: 10\n    wind: [1, 0, 0]\n'
                      '    obstacles: [0, 0, 1, 1]\n    step_rate: 30\n')
    ros.start('simulator', '--ros-args', '--params-file', str(params), '-p', 'k2:=1',
              '-p', 'particle_count:=200', '-p', 'lifetime_range:=[5, 9]')
    cli = Cli(ros)
    assert cli.value('k1') == 10.0 and cli.get('k1').type == ParameterType.PARAMETER_DOUBLE
    assert cli.value('k2') == 1.0 and cli.value('step_rate') == 30.0
    assert cli.value('wind') == [1.0, 0.0, 0.0]
    assert cli.value('obstacles') == [0.0, 0.0, 1.0, 1.0]
    assert cli.value('lifetime_range') == [5, 9]
    # an empty list on the command line clears the params file's spheres
    ros.start('simulator', '--ros-args', '-r', '__ns:=/empty', '--params-file', PARAMS,
              '-p', 'particle_count:=200', '-p', 'obstacles:=[]')
    empty = Cli(ros, '/empty/simulator')
    assert empty.value('obstacles') == [] and empty.value('k1') == 30.0
