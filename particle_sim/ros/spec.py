"""One parameter's declaration and limits: :class:`Spec`, checked without ROS.

The parameter tables (``*_params.py``) are lists of specs; :mod:`particle_sim.ros.params`
declares them on a node and enforces them. No ROS imports, so the tables can be read and
checked anywhere (the viewer's panel takes its choices from them).
"""

import math
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence

from particle_sim.wire.reports import shorten

NUMBER_ARRAYS = ('double[]', 'integer[]')
# [characters] of any string parameter (and of each element of a string array): PATH_MAX, the
# longest path the kernel takes; no frame, name, colour or path needs more.
MAX_STRING = 4096


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default, meaning, and the limits the on-set callback enforces.

    ``kind`` is ``bool``, ``int``, ``float``, ``str``, ``'double[]'``, ``'integer[]'`` or
    ``'string[]'``. ``lo``/``hi`` bound a number (or every element of a number array),
    ``length`` fixes an array's length, ``choices`` lists the allowed strings, ``positive``
    excludes zero. ``rule(value)`` returns a reason for what the rest cannot say (the order of
    a range, the shape of a list of spheres), and ``constraints`` says it in words for
    ``ros2 param describe``. ``limits_reason`` says why the bounds are where they are; it
    ends every range refusal. ``name_kind`` (``topic`` or ``node_path``) makes each string a
    ROS name of that kind, judged by rclpy's validators in :mod:`particle_sim.ros.params`.
    A string (and every element of a string array) must not be empty unless ``allow_empty``:
    no frame, folder, file or name is ''; nor longer than :data:`MAX_STRING` characters. A
    refused value is quoted cut short (it may come from another host).
    """

    name: str
    kind: Any
    default: Any
    description: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    positive: bool = False
    length: Optional[int] = None
    choices: Optional[Sequence[str]] = None
    read_only: bool = False
    units: str = ''
    limits_reason: str = ''
    name_kind: Optional[str] = None
    rule: Optional[Callable[[Any], Optional[str]]] = None
    constraints: str = ''
    allow_empty: bool = False

    def check(self, value: Any) -> Optional[str]:
        """Return None when ``value`` is acceptable, else the reason it is not."""
        reason = self._check(value)
        if reason and self.limits_reason and 'must be' in reason:
            reason = f'{reason}: {self.limits_reason}'
        if reason is None and self.rule is not None:
            reason = self.rule(value)
        return reason

    def _check(self, value: Any) -> Optional[str]:
        name = self.name
        if self.kind in (float, *NUMBER_ARRAYS):
            values = [value] if self.kind is float else list(value)
            if self.length is not None and len(values) != self.length:
                return f'{name} must have exactly {self.length} values, got {len(values)}'
            for x in values:
                if not math.isfinite(x):
                    return f'{name} must be finite, got {x}'
                if self.positive and x <= 0:
                    return f'{name} must be > 0, got {x}'
                if self.lo is not None and x < self.lo:
                    return f'{name} must be >= {self._bound(self.lo)}, got {x}'
                if self.hi is not None and x > self.hi:
                    return f'{name} must be <= {self._bound(self.hi)}, got {x}'
        elif self.kind is int:
            if self.positive and value <= 0:
                return f'{name} must be > 0, got {value}'
            if self.lo is not None and value < self.lo:
                return f'{name} must be >= {int(self.lo)}, got {value}'
            if self.hi is not None and value > self.hi:
                return f'{name} must be <= {int(self.hi)}, got {value}'
        elif self.kind in (str, 'string[]'):
            strings = [value] if self.kind is str else list(value)
            if not self.allow_empty and any(v == '' for v in strings):
                return f'{name} must not be empty' if self.kind is str else \
                    f'{name} must not hold an empty string'
            longest = max((len(v) for v in strings), default=0)
            if longest > MAX_STRING:
                return (f'{name} must be at most {MAX_STRING} characters (PATH_MAX), got '
                        f'{longest}')
            if self.kind is str and self.choices and value not in self.choices:
                return f"{name} must be one of {', '.join(self.choices)}, got '{shorten(value)}'"
        return None

    def _bound(self, x: float) -> Any:
        return int(x) if self.kind == 'integer[]' else x


def choices(specs: Sequence[Spec], name: str) -> Sequence[str]:
    """The allowed strings of the parameter ``name`` (what a panel offers)."""
    spec = next(s for s in specs if s.name == name)
    if not spec.choices:
        raise ValueError(f'parameter {name} has no choices')
    return spec.choices
