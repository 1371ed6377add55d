"""``--help`` of a node: usage, what it does, and every parameter from its table. No ROS.

Printed before rclpy starts, so asking for help never joins a DDS domain.
"""

import re
import textwrap
from typing import Any, Optional, Sequence

from particle_sim.ros.spec import Spec

_ROS_TYPES = {bool: 'bool', int: 'integer', float: 'double', str: 'string',
              'double[]': 'double[]', 'integer[]': 'integer[]', 'string[]': 'string[]'}
WIDTH = 99


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_value(v) for v in value) + ']'
    return f'{value:g}' if isinstance(value, float) else str(value)


def limits(spec: Spec) -> str:
    """The accepted values in words: an interval, the choices, an array length."""
    parts = []
    if spec.choices:
        parts.append('one of ' + ', '.join(spec.choices))
    if spec.lo is not None or spec.hi is not None or spec.positive:
        lo = spec.lo if spec.lo is not None else '-inf'
        left = '(' if spec.positive and (spec.lo is None or spec.lo <= 0) else '['
        hi = spec.hi if spec.hi is not None else 'inf'
        fmt = (lambda x: f'{x:g}') if spec.kind not in (int, 'integer[]') \
            else (lambda x: str(int(x)))
        lo_text = fmt(lo) if not isinstance(lo, str) else lo
        hi_text = fmt(hi) if not isinstance(hi, str) else hi
        parts.append(f'{left}{lo_text}, {hi_text}]' + (f' {spec.units}' if spec.units else ''))
    elif spec.units:
        parts.append(spec.units)
    if spec.length is not None:
        parts.append(f'{spec.length} values')
    return '; '.join(parts)


def format_help(prog: str, summary: str, specs: Sequence[Spec],
                usage: Optional[str] = None, notes: str = '') -> str:
    """The help text: usage line, ``summary`` (its first paragraph: a module docstring will
    do), ``notes``, then one entry per parameter."""
    usage = usage or f'{prog} [--ros-args [-p NAME:=VALUE]... [--params-file FILE] ' \
                     '[-r FROM:=TO]...]'
    first = re.sub(r':\w+:`~?([^`]*)`', r'\1', summary.strip().split('\n\n')[0])
    first = first.replace('``', '')
    out = [f'usage: {usage}', '', textwrap.fill(' '.join(first.split()), WIDTH)]
    if notes:
        out += ['', notes.rstrip()]
    out += ['', textwrap.fill('parameters (-p NAME:=VALUE or --params-file at start-up; '
                              '`ros2 param set` while running, unless read-only):', WIDTH)]
    for s in specs:
        head = f'  {s.name} ({_ROS_TYPES.get(s.kind, s.kind)}, default {_value(s.default)}'
        bounds = limits(s)
        head += (f', {bounds}' if bounds else '') + (', read-only' if s.read_only else '') + ')'
        out.append(textwrap.fill(head, WIDTH, subsequent_indent=' ' * 6))
        text = ' '.join(t for t in (s.description, s.constraints, s.limits_reason) if t)
        out.append(textwrap.fill(text, WIDTH, initial_indent=' ' * 6,
                                 subsequent_indent=' ' * 6))
    return '\n'.join(out) + '\n'


def wants_help(plain: Sequence[str]) -> bool:
    return '-h' in plain or '--help' in plain
