"""Whether a particle count fits in memory: the bytes it needs against what the process may get.

No ROS imports. A count is refused (start-up or ``ros2 param set``) when its bytes exceed the
headroom, with the number of bytes it would take, instead of being accepted and then failing
on every allocation. The need per particle:

- the state arrays of :class:`~particle_sim.core.system.ParticleSystem` (x, v, segments, m,
  life, born, respawned): :data:`STATE_BYTES`, from their dtypes;
- :data:`WORK_BYTES` of temporaries (respawn draws, colours, the numpy backend's
  intermediates), measured: growing from 20k to 2M particles peaks at 358 B per particle with
  either backend, of which 117 are state and 160 the two segment frames (measured before
  the cloud and the third frame of each pool);
- every particle topic's frames: :data:`FRAME_BYTES` per particle and message, times
  :data:`FRAMES_IN_FLIGHT` (the frame pipe's pool).

The count is judged as if none of the old arrays were freed first (they are freed only after
the new ones are filled), so growing needs the new count's whole footprint free. The headroom
is the least of ``MemAvailable`` (``/proc/meminfo``), the address-space limit ``RLIMIT_AS``
minus the process's ``VmSize``, and a cgroup v2 ``memory.max`` minus ``memory.current``.
"""

import math
import os
import resource
from typing import Callable, List, Mapping, Optional, Tuple

import numpy as np

from particle_sim.transport.frame_pipe import DEPTH
from particle_sim.wire.cloud import POINT_STEP

# (shape per particle, dtype) of every state array of ParticleSystem (see _alloc)
_STATE = (((2, 3), np.float64), ((3,), np.float64), ((3,), np.float64), ((), np.float64),
          ((), np.int32), ((), np.int64), ((), np.bool_))
STATE_BYTES = sum(int(np.prod(shape)) * np.dtype(dt).itemsize for shape, dt in _STATE)
WORK_BYTES = 100  # [bytes/particle] temporaries, measured (see the module docstring)
# [bytes/particle] of each particle topic's message: a LINE_LIST segment is 2 points of 24 B
# and 2 colours of 16 B; a cloud point 22 B (wire/cloud.py). Both may be read at once.
FRAME_BYTES: Mapping[str, int] = {'particles/segments': 80, 'particles/cloud': POINT_STEP}
FRAMES_IN_FLIGHT = DEPTH  # frames per topic the pipe keeps (filled, waiting, being sent)


def bytes_needed(n: int, frame_bytes: Mapping[str, int] = FRAME_BYTES) -> int:
    """Bytes ``n`` particles take: state, temporaries and every topic's frames in flight."""
    per = STATE_BYTES + WORK_BYTES + FRAMES_IN_FLIGHT * sum(frame_bytes.values())
    return int(n) * per


def _kib_field(path: str, key: str) -> Optional[int]:
    """The ``key: <n> kB`` line of a /proc file, in bytes, or None."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key + ':'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def _meminfo_available(path: str = '/proc/meminfo') -> Optional[int]:
    return _kib_field(path, 'MemAvailable')


def _vm_size(path: str = '/proc/self/status') -> int:
    return _kib_field(path, 'VmSize') or 0


def _cgroup_room(root: str = '/sys/fs/cgroup') -> Optional[int]:
    """memory.max - memory.current of this process's cgroup (v2), or None if unlimited."""
    try:
        with open('/proc/self/cgroup') as f:
            rel = next((ln.split(':', 2)[2].strip() for ln in f if ln.startswith('0::')), None)
        if rel is None:
            return None
        folder = os.path.join(root, rel.lstrip('/'))
        with open(os.path.join(folder, 'memory.max')) as f:
            limit = f.read().strip()
        if limit == 'max':
            return None
        with open(os.path.join(folder, 'memory.current')) as f:
            return int(limit) - int(f.read().strip())
    except (OSError, ValueError, StopIteration):
        return None


def headroom(available: Callable[[], Optional[int]] = _meminfo_available,
             vm_size: Callable[[], int] = _vm_size,
             as_limit: Callable[[], int] = lambda: resource.getrlimit(resource.RLIMIT_AS)[0],
             cgroup: Callable[[], Optional[int]] = _cgroup_room) -> Tuple[float, str]:
    """(bytes this process may still allocate, what limits it)."""
    rooms: List[Tuple[float, str]] = []
    avail = available()
    if avail is not None:
        rooms.append((avail, 'MemAvailable'))
    limit = as_limit()
    if limit not in (resource.RLIM_INFINITY, -1):
        rooms.append((limit - vm_size(), f'the address-space limit (RLIMIT_AS {limit} bytes, '
                      'minus what the process maps)'))
    room = cgroup()
    if room is not None:
        rooms.append((room, "the cgroup's memory.max"))
    return min(rooms) if rooms else (math.inf, 'no limit')


def room_problem(what: str, need: float, held: float = 0,
                 room: Optional[Tuple[float, str]] = None) -> Optional[str]:
    """Why ``need`` more bytes (beyond ``held``, what the process holds of them already) do
    not fit in the headroom, or None; the reason starts with ``what`` and gives the bytes."""
    free, limit = room if room is not None else headroom()
    if need - held <= free:
        return None
    return f'{what}, more than the {int(max(free, 0))} bytes {limit} leaves'


def count_problem(n: int, current: int = 0, room: Optional[Tuple[float, str]] = None,
                  frame_bytes: Mapping[str, int] = FRAME_BYTES) -> Optional[str]:
    """Why ``n`` particles do not fit (the bytes they need and the room), or None.

    Shrinking (``n <= current``) always fits: it frees memory.
    """
    if n <= current:
        return None
    need = bytes_needed(n, frame_bytes)
    per = need // max(n, 1)
    return room_problem(f'particle_count {n} needs {need} bytes ({per} B per particle: state, '
                        f'temporaries and {FRAMES_IN_FLIGHT} frames per particle topic)', need,
                        room=room)
