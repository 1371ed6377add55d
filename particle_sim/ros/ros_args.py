"""A node's command line: split it, judge the ``--ros-args`` before rclpy does, explain the rest.

rcl refuses a bad ROS argument with a multi-line error full of lexer details ("Couldn't parse
remap rule: '-r __node:=1bad'. Error: Expected lexeme type (18) not found, search ended at index
8, at /project/src/rcl/lexer_lookahead.c:239, ..."). :func:`check` judges each argument first
and says in one line what is wrong with it; :func:`explain` cuts what rcl (or rclpy) still
refuses down to one line that names the argument. Names are judged by rclpy's validators, which
call rmw's, so the rules are the ROS ones, not a copy. Nothing here starts DDS.
"""

import os
import re
from typing import Any, List, Mapping, Optional, Sequence, Tuple

import yaml

from particle_sim.ros.names import name_problem
from particle_sim.transport.files import FileProblem, read_regular

# Flags that take a value, and the ones that stand alone (rcl/arguments.h, Jazzy and Kilted).
VALUE_FLAGS = ('--params-file', '-p', '--param', '-r', '--remap', '-e', '--enclave',
               '--log-level', '--log-config-file', '--log-file-name')
SWITCHES = ('--enable-rosout-logs', '--disable-rosout-logs', '--enable-stdout-logs',
            '--disable-stdout-logs', '--enable-external-lib-logs',
            '--disable-external-lib-logs')


MAX_PARAMS_BYTES = 16 << 20  # a params file is a few kB; rcl would read any size whole


class ArgumentError(Exception):
    """A command-line argument that cannot work; the message is one line naming it."""


def split(argv: Sequence[str]) -> Tuple[List[str], List[str]]:
    """``(plain, ros)``: the program's own arguments and the ``--ros-args`` ones.

    ``argv`` excludes the program name. Each ``--ros-args`` opens a ROS block that a bare
    ``--`` closes (rcl's rule); the markers themselves are in neither list.
    """
    plain: List[str] = []
    ros: List[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif inside and arg == '--':
            inside = False
        elif inside:
            ros.append(arg)
        else:
            plain.append(arg)
    return plain, ros


def pairs(ros: Sequence[str]) -> List[Tuple[str, Optional[str]]]:
    """``[(flag, value)]`` for the ROS arguments; a value flag at the end has value None.

    Anything that is not a known flag comes back as ``(arg, None)``; rclpy names those.
    """
    out: List[Tuple[str, Optional[str]]] = []
    i = 0
    while i < len(ros):
        arg = ros[i]
        if arg in VALUE_FLAGS:
            out.append((arg, ros[i + 1] if i + 1 < len(ros) else None))
            i += 2
        else:
            out.append((arg, None))
            i += 1
    return out


def _at(mark: Any) -> str:
    return f'line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''


def yaml_problem(e: yaml.YAMLError) -> str:
    """PyYAML's error in one line: the problem and where, and what it was inside of."""
    problem = getattr(e, 'problem', None) or str(e).splitlines()[0]
    text = problem + (f' at {_at(e.problem_mark)}' if getattr(e, 'problem_mark', None) else '')
    context, mark = getattr(e, 'context', None), getattr(e, 'context_mark', None)
    if context and mark is not None:
        text += f' ({context} at {_at(mark)})'
    return text


def check_params_file(path: str, flag: str = '--params-file') -> None:
    """Raise :class:`ArgumentError` unless ``path`` is a readable YAML mapping."""
    where = f'{flag} {path}'
    if not os.path.exists(path):
        raise ArgumentError(f'{where}: no such file')
    if os.path.isdir(path):
        raise ArgumentError(f'{where}: is a directory, not a YAML file')
    if not os.path.isfile(path):
        raise ArgumentError(f'{where}: not a regular file')
    try:  # opened without blocking, checked again on the descriptor, bounded
        text = read_regular(path, MAX_PARAMS_BYTES, '16 MiB')
    except FileProblem as e:
        raise ArgumentError(f'{where}: {e}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ArgumentError(f'{where}: not valid YAML: {yaml_problem(e)}') from None
    if not isinstance(data, dict):
        raise ArgumentError(f'{where}: must map node names to ros__parameters, got '
                            f'{type(data).__name__ if data is not None else "an empty file"}')


def _check_remap(rule: str) -> None:
    where = f'-r {rule}'
    if ':=' not in rule:
        raise ArgumentError(f'{where}: a remap rule is FROM:=TO')
    lhs, to = rule.split(':=', 1)
    if '://' in lhs:  # rostopic:// or rosservice:// prefix
        lhs = lhs.split('://', 1)[1]
    node = None
    if ':' in lhs:  # node-specific rule: node:from:=to
        node, lhs = lhs.split(':', 1)
    if node is not None:
        problem = name_problem('node', node)
        if problem:
            raise ArgumentError(f"{where}: '{node}' is not a node name: {problem}")
    if not lhs or not to:
        raise ArgumentError(f'{where}: a remap rule is FROM:=TO, both non-empty')
    names: Tuple[Tuple[str, str], ...]
    if lhs in ('__node', '__name'):
        kind, names = 'node', ((to, 'the new node name'),)
    elif lhs == '__ns':
        kind, names = 'namespace', ((to, 'the new namespace'),)
    else:
        kind, names = 'topic', ((lhs, 'FROM'), (to, 'TO'))
    for name, what in names:
        problem = name_problem(kind, name)
        if problem:
            noun = kind if kind == 'namespace' else f'{kind} name'
            raise ArgumentError(f"{where}: {what} '{name}' is not a valid {noun}: {problem}")


_PARAM_NAME = re.compile(r'^([^:]+:)?[A-Za-z_][A-Za-z0-9_.]*$')


def _check_param(rule: str) -> None:
    where = f'-p {rule}'
    if ':=' not in rule:
        raise ArgumentError(f'{where}: a parameter override is NAME:=VALUE')
    name, value = rule.split(':=', 1)
    if not _PARAM_NAME.match(name):
        raise ArgumentError(f"{where}: '{name}' is not a parameter name")
    try:
        yaml.safe_load(value)
    except yaml.YAMLError as e:
        raise ArgumentError(f"{where}: the value is not valid YAML: {yaml_problem(e)}") \
            from None


def check(ros: Sequence[str]) -> None:
    """Raise :class:`ArgumentError` for the first ROS argument that cannot work."""
    for flag, value in pairs(ros):
        if flag not in VALUE_FLAGS:
            continue  # a switch, or unknown: rclpy names those
        if value is None:
            raise ArgumentError(f'{flag}: needs a value after it')
        if flag == '--params-file':
            check_params_file(value)
        elif flag in ('-r', '--remap'):
            _check_remap(value)
        elif flag in ('-p', '--param'):
            _check_param(value)
        elif flag in ('-e', '--enclave'):
            problem = name_problem('namespace', value)
            if problem:
                raise ArgumentError(f"{flag} {value}: not a valid enclave: {problem}")


MAX_DOMAIN_ID = 232  # Fast DDS: higher ids give UDP ports above 65535 (default port base)


def check_environment(environ: Mapping[str, str]) -> None:
    """Raise :class:`ArgumentError` for a ROS environment variable that cannot work."""
    domain = environ.get('ROS_DOMAIN_ID', '').strip()
    if domain and not (domain.isdigit() and int(domain) <= MAX_DOMAIN_ID):
        raise ArgumentError(f'ROS_DOMAIN_ID={domain}: must be an integer from 0 to '
                            f'{MAX_DOMAIN_ID} (Fast DDS derives its UDP ports from it)')


# rcl's error text: what it could not parse, the argument, its reason, then source locations.
_COULDNT_PARSE = re.compile(r"Couldn't parse (?P<what>[^:']+?): '(?P<arg>[^']*)'\.? "
                            r"(?:Error: )?(?P<why>.*)", re.S)
_TRAILING = re.compile(r"Couldn't parse trailing (?P<arg>\S+) flag\.? (?P<why>.*)", re.S)
_SOURCE = re.compile(r',? at /\S+:\d+')
_LEXER = re.compile(r'Expected lexeme|Expecting token|error not set|got \d+ at index')


def _tidy(text: str) -> str:
    text = _SOURCE.sub('', text)
    text = text.replace('failed to initialize rcl: ', '')
    return ' '.join(text.split()).rstrip(' .,')


def explain(error: BaseException) -> str:
    """One line for an error that rclpy raised about the command line (or a name)."""
    kind = type(error).__name__
    text = str(error)
    if kind == 'UnknownROSArgsError':
        unknown = re.findall(r"'([^']*)'", text) or [text]
        return (f"unknown ROS argument{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(unknown)} after --ros-args (see --help)")
    m = _TRAILING.search(text)
    if m:
        return f"{m['arg']}: {_tidy(m['why'])}"
    m = _COULDNT_PARSE.search(text)
    if m:
        why = _tidy(m['why'])
        if _LEXER.search(why):
            why = 'syntax error'
        return f"{m['arg']}: cannot parse the {m['what']}: {why}"
    if kind.endswith('NameException'):  # rclpy's three-line name errors
        lines = text.splitlines()
        head = lines[0].rstrip(':')
        name = lines[1].strip() if len(lines) > 1 else ''
        return f'{head} {name}'.strip()
    return _tidy(text.splitlines()[0] if text else kind)
