"""Launch arguments in, the node processes to start out: one plan for the launch file and demo.

No ROS imports (and no ``launch``): ``launch/particles_launch.py`` turns each
:class:`NodePlan` into a ``launch_ros`` ``Node`` action, and the ``demo`` into an argv list
(:meth:`NodePlan.ros_args`), so both start the same processes, and tests check the plan
without ``launch`` installed. Every bad argument is refused with one line naming it
(:class:`LaunchArgumentError`). Each node applies the Fast DDS profile of its role itself
(``ros/node_main.run``); the one variable the plan gives every node is the discovery range
(:func:`environment`: LOCALHOST unless the user asks for more, transport/discovery.py).
"""

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import yaml

from curve_animator import curve_file
from particle_sim.ros.simulator_params import MAX_PARTICLES
from particle_sim.transport import shards as sharding
from particle_sim.transport.dds import config_path
from particle_sim.transport.discovery import RANGES, VARIABLE, discovery_range

MAX_SHARDS = 64  # one simulator process each; far beyond what a machine's cores pay off
TRUE, FALSE = ('true', '1', 'yes', 'on'), ('false', '0', 'no', 'off')
_PLAIN = re.compile(r'[A-Za-z0-9_./~+-]+')

# (name, default, description): the launch file declares exactly these.
ARGUMENTS: Tuple[Tuple[str, str, str], ...] = (
    ('curve_file', '', "curve file for curve_animator: a path, or a bare name from the "
     "package's config/curves/ ('' keeps params.yaml's)"),
    ('particle_count', '', f'total particles, split over the shards: 1 to {MAX_PARTICLES} '
     "('' keeps params.yaml's count in every shard)"),
    ('headless', 'auto', 'viewer renders PNG frames instead of a window: true, false or auto '
     '(headless when there is no DISPLAY or WAYLAND_DISPLAY)'),
    ('use_viewer', 'true', 'start the viewer: true or false'),
    ('shards', '1', f'number of simulator processes, 1 to {MAX_SHARDS}; with more than one '
     'they run in /shard0 ... and share the setpoints'),
    ('discovery_range', '', f'how far DDS discovery reaches: {", ".join(RANGES)} (\'\' '
     f'takes {VARIABLE} if set, else LOCALHOST: this machine only; SUBNET for several '
     'machines, see docs/distributed.md)'),
)


class LaunchArgumentError(ValueError):
    """Bad launch arguments: one line per bad value, ``name:=value: what is wrong``."""


@dataclass(frozen=True)
class Options:
    """The launch arguments, checked. ``headless`` None means: decide from the display."""

    curve_file: str = ''
    particle_count: Optional[int] = None
    headless: Optional[bool] = None
    use_viewer: bool = True
    shards: int = 1
    discovery_range: str = ''  # '' : the user's variable, else LOCALHOST


@dataclass(frozen=True)
class NodePlan:
    """One node process: what ``ros2 run particle_sim <executable> --ros-args ...`` starts.

    ``parameters`` override the params file; ``remappings`` are (from, to) topic names;
    ``label`` names the process in the demo's logs (``simulator0``, ``viewer``, ...).
    """

    executable: str
    name: str
    label: str
    namespace: str = ''
    parameters: Dict[str, Any] = field(default_factory=dict)
    remappings: Tuple[Tuple[str, str], ...] = ()

    def ros_args(self) -> List[str]:
        """``--ros-args`` items (after the params file) giving this plan's namespace,
        parameters and remappings."""
        args = ['-r', f'__ns:=/{self.namespace}'] if self.namespace else []
        for name, value in self.parameters.items():
            args += ['-p', f'{name}:={yaml_value(value)}']
        for src, dst in self.remappings:
            args += ['-r', f'{src}:={dst}']
        return args


def yaml_value(value: Any) -> str:
    """``value`` as the YAML text a ``-p name:=text`` override parses back to the same value."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_value(v) for v in value) + ']'
    if isinstance(value, str):
        # plain when it is a simple word YAML reads back as this string, else single-quoted
        plain = bool(_PLAIN.fullmatch(value)) and yaml.safe_load(value) == value
        return value if plain else "'" + value.replace("'", "''") + "'"
    return repr(value)


def has_display(environ: Mapping[str, str]) -> bool:
    return bool(environ.get('DISPLAY') or environ.get('WAYLAND_DISPLAY'))


def _boolean(name: str, text: str, errors: List[str], auto: bool = False) -> Optional[bool]:
    t = text.strip().lower()
    if t in TRUE:
        return True
    if t in FALSE:
        return False
    if auto and t in ('auto', ''):
        return None
    errors.append(f"{name}:={text}: must be true or false{' or auto' if auto else ''}")
    return None


def _whole(name: str, text: str, lo: int, hi: int, errors: List[str]) -> Optional[int]:
    """``text`` as an integer ('100000', '1e5', '100_000'), else None and an error line."""
    try:
        value = float(text) if any(c in text for c in '.eE') else int(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value) or value != int(value):
        errors.append(f'{name}:={text}: must be a whole number from {lo} to {hi}')
        return None
    return int(value)


def parse(arguments: Mapping[str, str]) -> Options:
    """The launch arguments' strings (``LaunchConfiguration`` values) -> checked Options.

    Raises :class:`LaunchArgumentError` naming every bad value, one line each.
    """
    raw = {name: default for name, default, _ in ARGUMENTS}
    unknown = sorted(set(arguments) - set(raw))
    errors = [f'{name}: not an argument of particles_launch.py (it takes '
              f'{", ".join(raw)})' for name in unknown]
    raw.update({k: str(v) for k, v in arguments.items() if k in raw})
    shards = _whole('shards', raw['shards'].strip(), 1, MAX_SHARDS, errors)
    count_text = raw['particle_count'].strip()
    count = _whole('particle_count', count_text, 1, MAX_PARTICLES, errors) if count_text \
        else None
    headless = _boolean('headless', raw['headless'], errors, auto=True)
    use_viewer = _boolean('use_viewer', raw['use_viewer'], errors)
    if shards is None:  # the other checks need a shard count
        raise LaunchArgumentError('\n'.join(errors))
    options = Options(curve_file=raw['curve_file'].strip(), particle_count=count,
                      headless=headless, use_viewer=use_viewer is not False, shards=shards,
                      discovery_range=raw['discovery_range'].strip().upper())
    errors += problems(options)
    if errors:
        raise LaunchArgumentError('\n'.join(errors))
    return options


def launch_spelling(name: str, value: Any) -> str:
    return f'{name}:={value}'


def problems(o: Options, spell: Callable[[str, Any], str] = launch_spelling) -> List[str]:
    """What is wrong with ``o`` (already typed, as the demo's options are): one line each.

    ``spell(name, value)`` writes an argument as its user typed it (``shards:=0``).
    """
    out = []
    if o.discovery_range and o.discovery_range not in RANGES:
        out.append(f'{spell("discovery_range", o.discovery_range)}: must be one of '
                   f'{", ".join(RANGES)}')
    if not 1 <= o.shards <= MAX_SHARDS:
        out.append(f'{spell("shards", o.shards)}: must be a whole number from 1 to '
                   f'{MAX_SHARDS}')
    if o.particle_count is not None:
        if not 1 <= o.particle_count <= MAX_PARTICLES:
            out.append(f'{spell("particle_count", o.particle_count)}: must be a whole number '
                       f'from 1 to {MAX_PARTICLES}')
        elif o.particle_count < o.shards:
            out.append(f'{spell("particle_count", o.particle_count)}: fewer particles than '
                       f'{spell("shards", o.shards)} (each simulator needs at least one)')
    if o.curve_file:
        where = config_path('curves')
        path = curve_file.resolve(o.curve_file, where)
        if not os.path.exists(path):  # a FIFO or a folder is named by load() below
            names = sorted(os.listdir(where)) if os.path.isdir(where) else []
            out.append(f'{spell("curve_file", o.curve_file)}: no such file (installed '
                       f'curves: {", ".join(names) or "none"})')
        else:
            try:
                curve_file.load(path)
            except curve_file.CurveFileError as e:
                out.append(f'{spell("curve_file", o.curve_file)}: {e}')
    return out


def environment(o: Options, environ: Mapping[str, str]) -> Dict[str, str]:
    """The variables every planned node starts with: the discovery range, ``o``'s, else the
    user's ``ROS_AUTOMATIC_DISCOVERY_RANGE`` in ``environ``, else LOCALHOST. Raises
    ValueError for a range that is none of :data:`RANGES`."""
    return {VARIABLE: discovery_range(environ, o.discovery_range or None)}


def shard(i: int, parameters: Mapping[str, Any]) -> NodePlan:
    """Shard i's simulator: in ``/shard<i>`` with its own seed, on the global setpoints and
    scene (transport/shards.py), with ``parameters`` on top."""
    return NodePlan('simulator', 'simulator', f'simulator{i}', namespace=sharding.namespace(i),
                    parameters={'seed': sharding.seed(i), **parameters},
                    remappings=tuple(sharding.remaps()))


def plan(o: Options, environ: Mapping[str, str],
         viewer_parameters: Optional[Mapping[str, Any]] = None) -> List[NodePlan]:
    """The simulators (one per shard), the curve_animator and, if wanted, the viewer.

    ``environ`` decides ``headless`` when it is None (auto); ``viewer_parameters`` are added to
    the viewer's overrides (the demo's output folder and frame interval).
    """
    counts = sharding.shares(o.particle_count, o.shards) if o.particle_count else None
    nodes = []
    for i in range(o.shards):
        params: Dict[str, Any] = {}
        if counts:
            params['particle_count'] = counts[i]
        nodes.append(shard(i, params) if o.shards > 1 else
                     NodePlan('simulator', 'simulator', 'simulator', parameters=params))
    anim: Dict[str, Any] = {}
    if o.curve_file:
        path = curve_file.resolve(o.curve_file, config_path('curves'))
        anim['curve_file'] = os.path.abspath(path)
    nodes.append(NodePlan('curve_animator', 'curve_animator', 'curve_animator',
                          parameters=anim))
    if o.use_viewer:
        headless = (not has_display(environ)) if o.headless is None else o.headless
        viewer: Dict[str, Any] = {'headless': headless}
        if o.shards > 1:
            viewer['cloud_topics'] = sharding.cloud_topics(o.shards)
            viewer['simulator_node'] = sharding.simulator_node(0)
        viewer.update(viewer_parameters or {})
        nodes.append(NodePlan('viewer', 'viewer', 'viewer', parameters=viewer))
    return nodes


def argv(node: NodePlan, exe_dir: str, params_file: str) -> List[str]:
    """The command line that starts ``node`` from ``exe_dir`` with ``params_file`` first."""
    return [os.path.join(exe_dir, node.executable), '--ros-args', '--params-file', params_file,
            *node.ros_args()]

