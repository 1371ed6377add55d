"""ros/params.py: the on-set callback only judges, the post-set callback applies."""

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.parameter import Parameter, get_parameter_value

from particle_sim.ros import params
from particle_sim.ros.simulator_params import SPECS as SIMULATOR_SPECS
from particle_sim.ros.spec import Spec, choices
from particle_sim.ros.viewer_params import SPECS as VIEWER_SPECS

SPECS = [Spec('k', float, 1.0, 'A gain.', lo=0.0, hi=10.0,
              rule=lambda k: 'k of 3 is odd' if k == 3.0 else None),
         Spec('lo', int, 1, 'Lower bound.', lo=0, hi=100),
         Spec('hi', int, 5, 'Upper bound.', lo=0, hi=100)]


class FakeNode:
    """What install() uses of a node: the two callback registrations and a logger."""

    def __init__(self):
        self.pre_set, self.on_set, self.post_set, self.errors = [], [], [], []

    def add_pre_set_parameters_callback(self, cb):
        self.pre_set.append(cb)

    def add_on_set_parameters_callback(self, cb):
        self.on_set.append(cb)

    def add_post_set_parameters_callback(self, cb):
        self.post_set.append(cb)

    def get_logger(self):
        return self

    def error(self, text):
        self.errors.append(text)


@pytest.fixture
def node():
    n = FakeNode()
    n.values = {'k': 1.0, 'lo': 1, 'hi': 5}
    n.judged, n.applied = [], []

    def validate(candidate, changed):
        n.judged.append((dict(candidate), dict(changed)))
        return 'k of 7 is unlucky' if candidate['k'] == 7.0 else None

    n.cb = params.install(n, SPECS, n.values, validate,
                          lambda values, changed: n.applied.append((dict(values), changed)))
    return n


def test_the_three_callbacks_are_registered(node):
    assert node.pre_set == [node.cb.pre_set]
    assert node.on_set == [node.cb.on_set] and node.post_set == [node.cb.post_set]


def test_on_set_judges_the_whole_batch_and_changes_nothing(node):
    ok = node.cb.on_set([Parameter('k', value=2.0), Parameter('use_sim_time', value=True)])
    assert ok.successful
    assert node.judged == [({'k': 2.0, 'lo': 1, 'hi': 5}, {'k': 2.0})]
    assert node.values == {'k': 1.0, 'lo': 1, 'hi': 5} and not node.applied
    for batch, why in (([Parameter('k', value=11.0)], 'k must be <= 10'),
                       ([Parameter('k', value=3.0)], 'k of 3 is odd'),
                       ([Parameter('lo', value=9), Parameter('k', value=7.0)], 'unlucky')):
        result = node.cb.on_set(batch)
        assert not result.successful and why in result.reason
    # validate sees the whole batch merged into the current values
    assert node.cb.on_set([Parameter('lo', value=9), Parameter('hi', value=20)]).successful
    assert node.judged[-1] == ({'k': 1.0, 'lo': 9, 'hi': 20}, {'lo': 9, 'hi': 20})
    assert node.values == {'k': 1.0, 'lo': 1, 'hi': 5} and not node.applied


def test_post_set_updates_the_values_then_applies(node):
    node.cb.post_set([Parameter('lo', value=9), Parameter('hi', value=20),
                      Parameter('use_sim_time', value=True)])
    assert node.values == {'k': 1.0, 'lo': 9, 'hi': 20}
    assert node.applied == [({'k': 1.0, 'lo': 9, 'hi': 20}, {'lo': 9, 'hi': 20})]
    node.cb.post_set([Parameter('use_sim_time', value=False)])  # none of ours: nothing to do
    assert len(node.applied) == 1


def test_a_failing_apply_is_logged_not_raised():
    n = FakeNode()

    def boom(values, changed):
        raise RuntimeError('no')

    cb = params.install(n, SPECS, {'k': 1.0, 'lo': 1, 'hi': 5}, apply=boom)
    cb.post_set([Parameter('k', value=3.0)])
    assert n.errors and 'applying k failed' in n.errors[0]


def test_bad_start_up_values_raise_with_the_reason():
    with pytest.raises(ValueError, match='bad parameter at start-up: k of 3 is odd'):
        params.install(FakeNode(), SPECS, {'k': 3.0, 'lo': 9, 'hi': 5})


def test_choices_come_from_the_specs():
    assert choices(VIEWER_SPECS, 'render_mode') == ('lines', 'billboards')
    assert 'uniform' in choices(SIMULATOR_SPECS, 'color_mode')
    with pytest.raises(ValueError):
        choices(SPECS, 'k')


T = Parameter.Type
KINDS = {s.kind: s for s in [Spec('d', float, 1.0, ''), Spec('i', int, 1, ''),
                             Spec('s', str, '', ''), Spec('da', 'double[]', [], ''),
                             Spec('ia', 'integer[]', [1, 2], ''),
                             Spec('sa', 'string[]', [], ''), Spec('b', bool, False, '')]}


def cli(text, name='x'):
    """The Parameter ``ros2 param set /node x TEXT`` sends (the same YAML guess)."""
    return Parameter.from_parameter_msg(ParameterMsg(name=name, value=get_parameter_value(text)))


@pytest.mark.parametrize('kind, text, sent, want_type, want', [
    (float, '10', T.INTEGER, T.DOUBLE, 10.0),
    (float, '1e-3', T.STRING, T.DOUBLE, 0.001),  # YAML 1.1 needs a dot for a float
    (float, '2.5', T.DOUBLE, T.DOUBLE, 2.5),
    ('double[]', '[]', T.BOOL_ARRAY, T.DOUBLE_ARRAY, []),
    ('double[]', '[1, 1, 1, 1]', T.INTEGER_ARRAY, T.DOUBLE_ARRAY, [1.0, 1.0, 1.0, 1.0]),
    ('double[]', '[0, 0, 1.5, 0.5]', T.STRING, T.DOUBLE_ARRAY, [0.0, 0.0, 1.5, 0.5]),
    ('double[]', '[1e-05, 0.5]', T.STRING, T.DOUBLE_ARRAY, [1e-05, 0.5]),  # str() of a dump
    ('integer[]', '[]', T.BOOL_ARRAY, T.INTEGER_ARRAY, []),
    ('integer[]', '[10, 50]', T.INTEGER_ARRAY, T.INTEGER_ARRAY, [10, 50]),
    (int, '1e5', T.STRING, T.INTEGER, 100000),
    (int, '300.0', T.DOUBLE, T.INTEGER, 300),
    ('string[]', '[]', T.BOOL_ARRAY, T.STRING_ARRAY, []),
    ('string[]', '[a, 1]', T.STRING, T.STRING_ARRAY, ['a', '1']),
    (str, '42', T.INTEGER, T.STRING, '42'),
])
def test_the_clis_spellings_become_the_declared_type(kind, text, sent, want_type, want):
    p = cli(text)
    assert p.type_ == sent  # what the CLI really sends
    got = params.coerce(KINDS[kind], p)
    assert got.type_ == want_type and list(got.value) == want if isinstance(want, list) \
        else got.value == want and type(got.value) is type(want)


@pytest.mark.parametrize('kind, text', [
    (float, 'abc'), (float, 'true'), (float, '[1.0]'), (float, 'nan'),
    ('double[]', '[1, a]'), ('double[]', '[true, false]'), ('double[]', '3.0'),
    (int, '2.5'), ('integer[]', '[1.5, 2]'), (bool, '1'), (str, 'true'),
])
def test_what_is_no_spelling_of_the_type_is_left_for_rclpy_to_refuse(kind, text):
    p = cli(text)
    assert params.coerce(KINDS[kind], p) is p


def test_pre_set_coerces_only_our_parameters(node):
    out = node.cb.pre_set([cli('3', 'k'), cli('3', 'use_sim_time'), cli('4', 'lo')])
    assert [(p.name, p.type_, p.value) for p in out] == [
        ('k', T.DOUBLE, 3.0), ('use_sim_time', T.INTEGER, 3), ('lo', T.INTEGER, 4)]


def test_descriptors_show_type_range_and_array_rules():
    by_name = {s.name: s for s in SIMULATOR_SPECS}
    k1 = params.descriptor(by_name['k1'])
    assert k1.type == T.DOUBLE.value and k1.floating_point_range[0].to_value == 1e6
    assert k1.description.startswith('Attractor strength')
    o = params.descriptor(by_name['obstacles'])
    assert o.type == T.DOUBLE_ARRAY.value and 'radius > 0' in o.additional_constraints
    lt = params.descriptor(by_name['lifetime_range'])
    assert lt.type == T.INTEGER_ARRAY.value and 'min <= max' in lt.additional_constraints
    w = params.descriptor(by_name['wind'])
    assert w.additional_constraints == ('Exactly 3 values, each in [-1e+08, 1e+08], each '
                                        'finite. 1e+08 m/s per axis is the speed clip of the '
                                        'physics')


def test_no_string_parameter_takes_an_empty_string_unless_it_means_something():
    """'' is refused for every frame, folder, file, name and choice; only the two parameters
    whose '' has a meaning (a default bag name, the bag from the command line) take it."""
    from curve_animator.params import SPECS as ANIMATOR
    from particle_sim.ros.player_params import SPECS as PLAYER
    from particle_sim.ros.recorder_params import SPECS as RECORDER
    from particle_sim.ros.simulator_params import SPECS as SIMULATOR
    from particle_sim.ros.viewer_params import SPECS as VIEWER

    allowed = set()
    for table in (SIMULATOR, VIEWER, RECORDER, PLAYER, ANIMATOR):
        for s in table:
            if s.kind is str:
                reason = s.check('')
            elif s.kind == 'string[]':
                reason = s.check(['ok', ''])
            else:
                continue
            if reason is None:
                allowed.add(s.name)
            else:
                assert 'empty' in reason or 'must be one of' in reason, (s.name, reason)
    assert allowed == {'output', 'bag'}


def test_a_refused_choice_quotes_the_value_cut_short():
    from particle_sim.ros.simulator_params import SPECS

    spec = next(s for s in SPECS if s.name == 'color_mode')
    reason = spec.check('x' * 4000)
    assert len(reason) < 300 and '(4000 characters)' in reason


def test_no_string_parameter_is_longer_than_path_max():
    """A 1 MB frame id or path from another host is refused by its length alone."""
    from particle_sim.ros.simulator_params import SPECS as SIMULATOR
    from particle_sim.ros.spec import MAX_STRING
    from particle_sim.ros.viewer_params import SPECS as VIEWER

    by_name = {s.name: s for s in (*SIMULATOR, *VIEWER)}
    assert by_name['frame_id'].check('f' * MAX_STRING) is None
    assert by_name['frame_id'].check('f' * 1_000_000) == (
        'frame_id must be at most 4096 characters (PATH_MAX), got 1000000')
    assert 'at most 4096 characters' in by_name['output_dir'].check('d' * 5000)
    assert 'at most 4096' in by_name['segment_topics'].check(['a', 't' * 5000])
