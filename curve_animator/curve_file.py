"""The ASCII curve file: n >= 3 sets of values, one set per line.

Format (see docs/curve_animator.md):

- values are separated by whitespace or commas (one comma between two values at most);
- blank lines are ignored, and ``#`` starts a comment that runs to the end of the line;
- the optional header ``# columns: <name> <name> ...`` (before the first row) names the
  columns; without it the 7 columns of :data:`DEFAULT_COLUMNS` are expected.

Column names (:data:`CHANNELS`): ``emitter.x/.y/.z`` and ``attractor.x/.y/.z`` [m, frame
``map``], ``mass`` [kg, > 0] and the extra channel ``ejection.x/.y/.z`` (mean ejection velocity
[m/s]). A 3-D channel needs all three of its columns. Columns may come in any order.

Limits: at most :data:`MAX_BYTES` bytes and :data:`MAX_SETS` sets; position columns within
+-:data:`~particle_sim.core.limits.MAX_DISTANCE` m, ``mass`` in (0, ``MAX_MASS``] kg, ejection
within +-``MAX_SPEED`` m/s (so midpoints and coefficients cannot overflow). Only a regular file
is read, opened without blocking (a FIFO or a device is refused, never waited on).

Every problem raises :class:`CurveFileError` with the message ``path:line: what is wrong``;
line 0 means the file as a whole.
"""

import math
import os
import re
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple, Union

import numpy as np

from particle_sim.core.limits import MAX_DISTANCE, MAX_MASS, MAX_SPEED
from particle_sim.transport.files import FileProblem, read_regular, regular_size
from particle_sim.wire.reports import shorten

# channel name -> its column names, in the order the channel's vector takes them
CHANNELS: Dict[str, Tuple[str, ...]] = {
    'emitter': ('emitter.x', 'emitter.y', 'emitter.z'),
    'attractor': ('attractor.x', 'attractor.y', 'attractor.z'),
    'mass': ('mass',),
    'ejection': ('ejection.x', 'ejection.y', 'ejection.z'),
}
COLUMN_NAMES = tuple(c for cols in CHANNELS.values() for c in cols)
DEFAULT_COLUMNS = CHANNELS['emitter'] + CHANNELS['attractor'] + CHANNELS['mass']
POSITIVE_COLUMNS = ('mass',)
MAX_BYTES = 10 * 1024 * 1024
MIN_SETS = 3
MAX_SHOWN_PATH = 4096  # [characters] of a path in a message (Linux's PATH_MAX)
MAX_SETS = 10_000  # 10k segments: at 60 ticks/s and t_increment 0.005 a loop of 9 hours
# column -> largest magnitude it may take (units of the column)
BOUNDS: Dict[str, float] = {
    **{c: MAX_DISTANCE for c in CHANNELS['emitter'] + CHANNELS['attractor']},
    'mass': MAX_MASS,
    **{c: MAX_SPEED for c in CHANNELS['ejection']},
}

_NUMBER = re.compile(r'[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?', re.ASCII)
_NOT_FINITE = re.compile(r'[+-]?(nan|inf|infinity)', re.ASCII | re.IGNORECASE)
_SEPARATOR = re.compile(r'\s*,\s*|\s+')
_HEADER = re.compile(r'#\s*columns\s*:(.*)', re.IGNORECASE | re.DOTALL)
# Control characters other than tab and CR/LF mean the bytes are not text.
_CONTROL = re.compile(r'[\x00-\x08\x0b-\x0c\x0e-\x1f\x7f-\x9f]')


class CurveFileError(ValueError):
    """Anything wrong with a curve file; ``str(e)`` is ``path:line: what is wrong``."""

    def __init__(self, path: Union[str, 'os.PathLike[str]'], line: int, what: str) -> None:
        self.path, self.line, self.what = str(path), int(line), what
        # A path set over the network may be any length; a real one is under PATH_MAX.
        super().__init__(f'{shorten(self.path, MAX_SHOWN_PATH)}:{self.line}: {what}')


@dataclass(frozen=True)
class Curve:
    """A parsed file: ``values`` has shape (n, k), one column per name in ``columns``."""

    path: str
    columns: Tuple[str, ...]
    values: np.ndarray

    def channels(self) -> Dict[str, np.ndarray]:
        """Each channel in the file -> its values, shape (n, 1) or (n, 3), in CHANNELS order."""
        index = {name: i for i, name in enumerate(self.columns)}
        return {
            ch: self.values[:, [index[c] for c in cols]]
            for ch, cols in CHANNELS.items() if cols[0] in index
        }


def size(path: Union[str, 'os.PathLike[str]']) -> int:
    """The size in bytes of a curve file that may be read (nothing opened: ``stat`` only);
    raises :class:`CurveFileError` like :func:`load` for a missing, irregular or big file."""
    path = os.fspath(path)
    try:
        return regular_size(path, MAX_BYTES, '10 MB')
    except FileProblem as e:
        raise CurveFileError(path, 0, str(e)) from None


def resolve(path: str, installed_dir: str) -> str:
    """The file ``path`` names: as given, or a bare name of a curve in ``installed_dir``."""
    if not os.path.exists(path) and os.path.basename(path) == path:
        installed = os.path.join(installed_dir, path)
        if os.path.exists(installed):
            return installed
    return path


def load(path: Union[str, 'os.PathLike[str]']) -> Curve:
    """Read and parse the file at ``path``; raise :class:`CurveFileError` on any problem."""
    path = os.fspath(path)
    try:
        data = read_regular(path, MAX_BYTES, '10 MB')
    except FileProblem as e:
        raise CurveFileError(path, 0, str(e)) from None
    return parse(data, path)


def _decode(data: bytes, path: str) -> str:
    try:
        text = data.decode('utf-8-sig')
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b'\n') + 1
        raise CurveFileError(path, line, f'byte 0x{data[e.start]:02x} is not text') from None
    bad = _CONTROL.search(text)
    if bad:
        line = text.count('\n', 0, bad.start()) + 1
        raise CurveFileError(path, line, f'character 0x{ord(bad.group()):02x} is not text')
    return text


def _parse_header(names_text: str, path: str, line: int) -> Tuple[str, ...]:
    names = [n.lower() for n in _SEPARATOR.split(names_text.strip()) if n]
    if not names:
        raise CurveFileError(path, line, 'the columns header names no columns')
    seen = set()
    for name in names:
        if name not in COLUMN_NAMES:
            raise CurveFileError(path, line, f"unknown column name '{name}' (known: "
                                 + ', '.join(COLUMN_NAMES) + ')')
        if name in seen:
            raise CurveFileError(path, line, f"column name '{name}' appears twice")
        seen.add(name)
    for cols in CHANNELS.values():
        present = [c for c in cols if c in seen]
        if present and len(present) != len(cols):
            missing = ', '.join(c for c in cols if c not in seen)
            raise CurveFileError(path, line, f'a 3-D channel needs all of {", ".join(cols)}; '
                                 f'missing {missing}')
    return tuple(names)


def _parse_row(body: str, path: str, line: int, columns: Tuple[str, ...]) -> List[float]:
    tokens = _SEPARATOR.split(body)
    if len(tokens) != len(columns):
        raise CurveFileError(path, line,
                             f'expected {len(columns)} values, got {len(tokens)}'
                             if all(tokens) else 'empty value between commas')
    row = []
    for name, token in zip(columns, tokens, strict=True):
        if not token:
            raise CurveFileError(path, line, 'empty value between commas')
        if _NOT_FINITE.fullmatch(token):
            raise CurveFileError(path, line, f"{name} is '{token}': NaN and inf are not allowed")
        if not _NUMBER.fullmatch(token):
            raise CurveFileError(path, line, f"{name}: '{token[:40]}' is not a number")
        x = float(token)
        if not math.isfinite(x):
            raise CurveFileError(path, line, f"{name} is '{token[:40]}': too large to be finite")
        if name in POSITIVE_COLUMNS and x <= 0.0:
            raise CurveFileError(path, line, f'{name} must be > 0, got {token}')
        if abs(x) > BOUNDS[name]:
            raise CurveFileError(path, line, f'{name} is {token[:40]}: outside '
                                 f'+-{BOUNDS[name]:g}')
        row.append(x)
    return row


def parse(data: bytes, path: str = '<data>') -> Curve:
    """Parse the bytes of a curve file; ``path`` names it in error messages."""
    text = _decode(data, path)
    lines = text.split('\n')
    columns: Optional[Tuple[str, ...]] = None
    header_line = 0
    rows: List[List[float]] = []
    for number, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        header = _HEADER.match(stripped)
        if header:
            if rows or columns is not None:
                where = 'after the first row' if rows else f'twice (first on line {header_line})'
                raise CurveFileError(path, number, f'columns header {where}')
            columns, header_line = _parse_header(header.group(1), path, number), number
            continue
        body = stripped.split('#', 1)[0].strip()
        if not body:
            continue
        if columns is None:
            columns = DEFAULT_COLUMNS
        if len(rows) == MAX_SETS:
            raise CurveFileError(path, number, f'more than {MAX_SETS} sets of values (the '
                                 'limit)')
        rows.append(_parse_row(body, path, number, columns))
    if not rows:
        what = 'file is empty' if not text.strip() else 'no sets of values'
        raise CurveFileError(path, 0, f'{what}; need at least {MIN_SETS}')
    if len(rows) < MIN_SETS:
        last = len(lines) - (1 if lines[-1] == '' else 0)
        raise CurveFileError(path, last, f'only {len(rows)} sets of values; need at least '
                             f'{MIN_SETS}')
    assert columns is not None  # the header or the first row set them
    return Curve(str(path), tuple(columns), np.array(rows, dtype=float))
