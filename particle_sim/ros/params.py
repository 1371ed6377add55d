"""Declarative ROS parameters: one table of :class:`~particle_sim.ros.spec.Spec` per node.

Each node lists its parameters as ``Spec`` rows (ros/spec.py). :func:`declare` turns them into
``ParameterDescriptor``\\ s (description, range with ``step=0.0`` for floats, ``read_only``,
the array rules as ``additional_constraints``), and :func:`install` adds three callbacks: the
pre-set one takes a value in the spelling the CLI sends (:func:`coerce`), the on-set one
validates a whole batch and changes nothing, so an atomic set is judged as one, and the
post-set one applies the batch once rclpy has stored it.

How ``ros2 param set`` sends values (rclpy's ``get_parameter_value``, a YAML guess): ``10`` as
an INTEGER, ``[1, 2]`` as an INTEGER_ARRAY, ``[]`` as a BOOL_ARRAY, ``1e-3`` and ``[1, 2.5]``
as STRINGs; ``ros2 param load`` sends a dump's values the same way, one parameter per call, and
an override like ``-p k1:=10`` arrives typed by rcl's parser. rclpy refuses each of them for a
double or double-array parameter before any on-set callback runs, so :func:`coerce` turns them
into the declared type first: at declaration for the overrides, in the pre-set callback for
every set. The declared type, and what ``ros2 param describe`` shows, stay as they are.
"""

import array
import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from particle_sim.ros.names import name_problem
from particle_sim.ros.spec import Spec
from particle_sim.wire.reports import shorten

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
    'double[]': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'integer[]': ParameterType.PARAMETER_INTEGER_ARRAY,
    'string[]': ParameterType.PARAMETER_STRING_ARRAY,
}
T = Parameter.Type
_ARRAYS = (T.BYTE_ARRAY, T.BOOL_ARRAY, T.INTEGER_ARRAY, T.DOUBLE_ARRAY, T.STRING_ARRAY)

# name -> value; validate(candidate, changed), apply(values, changed)
Values = Dict[str, Any]
Validate = Callable[[Values, Values], Optional[str]]
Apply = Callable[[Values, Values], None]


def _number(x: Any) -> Optional[float]:
    """``x`` (an int, float or numeric string, not a bool) as a finite float, else None."""
    if isinstance(x, bool):
        return None
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _items(text: str) -> Optional[List[Any]]:
    """The items of a YAML list written as a string ('[1, 2.5]', '[1e-05, 0.5]'), or None."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    return value if isinstance(value, list) else None


def _converted(kind: Any, t: Any, value: Any) -> Any:
    """``value`` of type ``t`` as a value of the spec kind ``kind``, or None if it is not one."""
    if kind is float and t in (T.INTEGER, T.STRING):
        return _number(value)
    if kind is int and t in (T.DOUBLE, T.STRING):
        x = _number(value)
        return int(x) if x is not None and x == int(x) else None
    if kind is str and t in (T.INTEGER, T.DOUBLE):
        return str(value)
    if kind in ('double[]', 'integer[]', 'string[]'):
        if t == T.STRING:
            items = _items(value)
        elif t in _ARRAYS:
            items = list(value)
        elif t == T.NOT_SET and value is None:
            items = []  # rcl's parser gives an override of [] no type at all
        else:
            return None
        if items is None:
            return None
        if kind == 'string[]':
            return [str(v) for v in items] if all(not isinstance(v, (list, dict))
                                                   for v in items) else None
        maybe = [_number(v) for v in items]
        nums = [x for x in maybe if x is not None]
        if len(nums) != len(maybe):
            return None
        if kind == 'double[]':
            return nums
        return [int(x) for x in nums] if all(x == int(x) for x in nums) else None
    return None


def coerce(spec: Spec, param: Parameter) -> Parameter:
    """``param`` as the declared type of ``spec`` when its value spells one (an INTEGER for a
    double, an INTEGER_ARRAY or an empty BOOL_ARRAY for a double array, a numeric STRING);
    anything else unchanged, for rclpy to refuse by type."""
    t = Parameter.Type(param.type_)
    want = Parameter.Type(_TYPES[spec.kind])
    if t == want:
        return param
    value = param.value
    if isinstance(value, array.array):
        value = list(value)
    converted = _converted(spec.kind, t, value)
    return param if converted is None else Parameter(param.name, want, converted)


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` that ``ros2 param describe`` shows."""
    text = spec.description + (f' [{spec.units}]' if spec.units else '')
    if spec.choices:
        text += ' One of: ' + ', '.join(spec.choices) + '.'
    d = ParameterDescriptor(
        name=spec.name, type=_TYPES[spec.kind], description=text, read_only=spec.read_only,
        additional_constraints=' '.join(
            c for c in (spec.constraints or _array_constraints(spec), spec.limits_reason) if c),
    )
    if spec.kind is float and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [
            FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)
        ]
    elif spec.kind is int and spec.lo is not None and spec.hi is not None:
        d.integer_range = [
            IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)
        ]
    return d


def _explain_range_refusals(node: Node, by_name: Dict[str, Spec]) -> None:
    """Refuse an out-of-range value with the spec's words (and its limits_reason).

    rclpy judges a descriptor's range before any on-set callback and answers "out of range.
    Min: .., Max: .."; this wraps that step of the node (``_apply_descriptor``, the same in
    Jazzy and Kilted) so a live set and a start-up override get the same reason. Without that
    method the refusal still happens, in rclpy's words.
    """
    original = getattr(node, '_apply_descriptor', None)
    if original is None:
        return

    def apply_descriptor(parameter: Parameter, descriptor: Optional[ParameterDescriptor] = None,
                         check_read_only: bool = True) -> SetParametersResult:
        result = original(parameter, descriptor, check_read_only)
        spec = by_name.get(parameter.name)
        if not result.successful and spec is not None and 'out of range' in result.reason:
            result.reason = spec.check(parameter.value) or result.reason
        return result

    node._apply_descriptor = apply_descriptor  # type: ignore[method-assign]


_WRONG_TYPE = re.compile(r"Trying to set parameter '(?P<name>[^']*)' to '(?P<value>.*)' of type "
                         r"'(?P<got>\w+)', expecting type '(?P<want>\w+)'")


def _declare_error(e: ParameterException) -> str:
    """One line for a start-up override that rclpy refused while declaring."""
    text = str(e)
    m = _WRONG_TYPE.search(text)
    if m:
        return (f"{m['name']} must be of type {m['want'].lower().replace('_', ' ')}, got "
                f"'{m['value']}' ({m['got'].lower().replace('_', ' ')})")
    m = re.search(r'Reason: (.*): [\w.]+$', text)
    return m.group(1) if m else text


def _array_constraints(spec: Spec) -> str:
    """Words for the limits of an array, which a descriptor's ranges cannot hold."""
    if spec.kind not in ('double[]', 'integer[]'):
        return ''
    parts = [f'exactly {spec.length} values' if spec.length else '']
    if spec.lo is not None and spec.hi is not None:
        parts.append(f'each in [{spec.lo:g}, {spec.hi:g}]')
    if spec.positive:
        parts.append('each > 0')
    parts.append('each finite' if spec.kind == 'double[]' else '')
    words = ', '.join(p for p in parts if p)
    return words[:1].upper() + words[1:] + '.'


def _overrides(node: Node) -> Dict[str, Parameter]:
    """The node's --params-file / -p values by name (rclpy keeps them in this attribute in
    Jazzy and Kilted alike); {} if a future rclpy stops doing so."""
    overrides = getattr(node, '_parameter_overrides', None)
    return overrides if isinstance(overrides, dict) else {}


def declare(node: Node, specs: Sequence[Spec],
            replaced: Optional[Mapping[str, str]] = None) -> Values:
    """Declare every spec on ``node``; return the current values (overrides applied).

    Each override is first put in the spec's type (:func:`coerce`: ``k1:=10`` is a double
    10.0). A parameter that starts as an empty list is declared by type and then set empty
    (rclpy would type ``[]`` a BYTE_ARRAY). A read-only one is declared writable, then given
    its real descriptor. ``replaced`` maps the names of earlier versions to what replaced
    them: an override of one raises ValueError, since rclpy would drop it silently.
    """
    _explain_range_refusals(node, {s.name: s for s in specs})
    overrides = _overrides(node)
    for old, new in (replaced or {}).items():
        if old in overrides:
            raise ValueError(f'bad parameter at start-up: {old} was replaced by {new}; '
                             f'see `ros2 param describe {node.get_name()} {new}`')
    values: Values = {}
    for s in specs:
        ptype = Parameter.Type(_TYPES[s.kind])
        override = overrides.get(s.name)
        if override is not None:
            override = overrides[s.name] = coerce(s, override)
        empty = override is not None and Parameter.Type(override.type_) == ptype \
            and isinstance(override.value, (list, tuple, array.array)) and not override.value
        typed = empty or (isinstance(s.default, list) and not s.default)
        d = descriptor(s)
        d.read_only = False
        try:
            p = node.declare_parameter(s.name, ptype if typed else s.default, d,
                                       ignore_override=empty)
        except ParameterException as e:  # a wrong type, or outside the descriptor's range
            raise ValueError(f'bad parameter at start-up: {_declare_error(e)}') from None
        if Parameter.Type(p.type_) == Parameter.Type.NOT_SET:
            node.set_parameters([Parameter(s.name, ptype, [])])
            p = node.get_parameter(s.name)
        if s.read_only:
            node.set_descriptor(s.name, descriptor(s))
        values[s.name] = list(p.value) if isinstance(p.value, (list, tuple, array.array)) \
            else p.value
    return values


@dataclass(frozen=True)
class Callbacks:
    """The callbacks :func:`install` registered, so tests can call them directly."""

    pre_set: Callable[[List[Parameter]], List[Parameter]]
    on_set: Callable[[List[Parameter]], SetParametersResult]
    post_set: Callable[[List[Parameter]], None]


def check_value(spec: Spec, value: Any) -> Optional[str]:
    """The spec's own check, then (``name_kind``) that each string is a valid ROS name."""
    reason = spec.check(value)
    if reason or spec.name_kind is None:
        return reason
    for name in ([value] if isinstance(value, str) else list(value)):
        problem = name_problem(spec.name_kind, name)
        if problem:
            noun = 'node name' if spec.name_kind == 'node_path' else f'{spec.name_kind} name'
            return f"{spec.name}: '{shorten(name)}' is not a valid {noun}: {problem}"
    return None


def install(
    node: Node,
    specs: Sequence[Spec],
    values: Values,
    validate: Optional[Validate] = None,
    apply: Optional[Apply] = None,
) -> Callbacks:
    """Coerce every set in the pre-set callback, validate it in the on-set callback, apply it
    in the post-set one.

    Before the set, each value the CLI spells differently becomes the declared type
    (:func:`coerce`). On set, nothing changes: each value is checked against its spec (its
    range and its ``rule``; no rule spans two parameters, so every single set, as ``ros2 param
    set`` and ``load`` send them, is judged on its own), then ``validate(candidate, changed)``
    may still refuse the batch, merged into the current values, with a reason (it may build
    what the values describe to judge them, but must not change the node). After rclpy has
    stored the batch, the post-set callback updates ``values`` (the node's live dict) and
    calls ``apply(values, changed)``; an exception there is logged, never raised into the
    executor. The start-up values are checked against their specs the same way: a bad one
    raises ValueError, which ``node_main`` prints as a one-line error.
    """
    by_name = {s.name: s for s in specs}

    def changes(params: List[Parameter]) -> Values:
        return {p.name: p.value for p in params if p.name in by_name}  # others: use_sim_time...

    def pre_set(params: List[Parameter]) -> List[Parameter]:
        return [coerce(by_name[p.name], p) if p.name in by_name else p for p in params]

    def on_set(params: List[Parameter]) -> SetParametersResult:
        for p in params:
            spec = by_name.get(p.name)
            reason = check_value(spec, p.value) if spec is not None else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        changed = changes(params)
        candidate = dict(values, **changed)
        reason = validate(candidate, changed) if validate is not None and changed else None
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def post_set(params: List[Parameter]) -> None:
        changed = changes(params)
        if not changed:
            return
        values.update(changed)
        if apply is None:
            return
        try:
            apply(values, changed)
        except Exception as e:  # noqa: BLE001 - the set happened; say what did not follow
            node.get_logger().error(f'applying {", ".join(changed)} failed: {e!r}')

    # Validate the launch-time overrides too, so a bad --params-file fails loudly.
    reason = None
    for s in specs:
        reason = reason or check_value(s, values[s.name])
    if reason:
        raise ValueError(f'bad parameter at start-up: {reason}')
    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(post_set)
    return Callbacks(pre_set, on_set, post_set)

