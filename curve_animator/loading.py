"""Loading a curve file off the executor thread: :class:`Loaded`, :class:`Loader`. No ROS.

A load reads and parses the file, computes the Bezier coefficients and the decimated drawing
of the markers; at the 10k-set limit that is about a tenth of a second, on a loaded machine a
few times more, which would stop the ticks if it ran in a parameter callback. The
:class:`Loader` runs one load at a time in its own thread; a newer request supersedes an older
one that has not started, and ``notify()`` (the node's guard condition) tells the executor a
result is ready, so the node switches curves between two ticks.
"""

import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import numpy as np

from curve_animator import bezier, curve_file, markers
from particle_sim.transport.worker import Worker


def file_key(path: str) -> Optional[Tuple[int, int, int]]:
    """What changes when the file does (None when it cannot be stat'ed)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_size, st.st_mtime_ns)


@dataclass
class Loaded:
    """A parsed curve file, ready to animate and draw.

    ``channels``: name -> values (n, 1 or 3); ``slices``: name -> columns in the stacked value
    vector; ``coeffs`` (n, 4, k); ``drawn``: the decimated markers (markers.drawings);
    ``key`` the file_key read before the file was; ``seconds`` how long loading took.
    """

    path: str
    key: Any
    channels: Dict[str, np.ndarray]
    slices: Dict[str, slice]
    coeffs: np.ndarray
    drawn: Dict[str, markers.Drawing]
    seconds: float = 0.0


def load(path: str, data: Optional[bytes] = None) -> Loaded:
    """Load the curve file at ``path`` (or parse ``data`` read from it); raises
    :class:`~curve_animator.curve_file.CurveFileError`."""
    t0 = time.perf_counter()
    key = file_key(path)
    curve = curve_file.load(path) if data is None else curve_file.parse(data, path)
    channels = curve.channels()
    slices, start = {}, 0
    for name, values in channels.items():
        slices[name] = slice(start, start + values.shape[1])
        start += values.shape[1]
    coeffs = bezier.coefficients(np.hstack(list(channels.values())))
    return Loaded(path, key, channels, slices, coeffs, markers.drawings(channels),
                  time.perf_counter() - t0)


@dataclass
class Job:
    """One request: ``kind`` (``set`` or ``poll``), the path, and once done the outcome."""

    token: int
    kind: str
    path: str
    value: str = ''  # the parameter value that asked for it
    key: Any = None  # the file_key a poll saw
    result: Optional[Loaded] = None
    error: Optional[curve_file.CurveFileError] = None


def newest_set(queue: Deque[Job], job: Job) -> List[Job]:
    """The loader's policy: a ``set`` drops every ``set`` not yet started; polls all stay."""
    dropped = [j for j in queue if j.kind == 'set'] if job.kind == 'set' else []
    for j in dropped:
        queue.remove(j)
    queue.append(job)
    return dropped


class Loader:
    """One background thread that loads curve files; ``notify()`` is called when one is done.

    :meth:`submit` returns the job's token; :meth:`take` the finished jobs, oldest first. Jobs
    not yet started when a newer ``set`` arrives are dropped (only the newest set counts).
    """

    def __init__(self, notify: Callable[[], None], load_fn: Callable[[str], Loaded] = load):
        self.notify, self.load_fn = notify, load_fn
        self._lock = threading.Lock()  # the token and the done jobs
        self._done: List[Job] = []
        self._token = 0
        self._worker: Worker[Job] = Worker(self._run, 'curve-loader', admit=newest_set)

    def submit(self, kind: str, path: str, value: str = '', key: Any = None) -> int:
        with self._lock:  # tokens reach the queue in their order
            self._token += 1
            self._worker.submit(Job(self._token, kind, path, value, key))
            return self._token

    def take(self) -> List[Job]:
        with self._lock:
            done, self._done = self._done, []
        return done

    @property
    def latest(self) -> int:
        """The token of the newest request."""
        with self._lock:
            return self._token

    def pending(self) -> bool:
        """True while a load is queued or running."""
        return self._worker.pending()

    def stop(self) -> None:
        self._worker.stop(2.0)

    def _run(self, jobs: List[Job]) -> None:
        """Worker thread: load one job's file; the outcome, good or bad, is in the job."""
        for job in jobs:
            try:
                job.result = self.load_fn(job.path)
            except curve_file.CurveFileError as e:
                job.error = e
            except Exception as e:  # noqa: BLE001 - any failure is reported as the file's
                job.error = curve_file.CurveFileError(job.path, 0, f'cannot load: {e!r}')
            with self._lock:
                self._done.append(job)
            self.notify()
