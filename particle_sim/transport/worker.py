"""One background thread for work handed over by another thread: :class:`Worker`. No ROS.

A node's executor thread must not parse a curve file or decode a 16 MB MarkerArray; it hands
the job to a worker and goes on. The worker owns the condition variable, the queue, the
stop and busy flags and the thread; the user gives what differs:

- ``work(jobs)``: runs the jobs (in the worker thread, without the lock held) and stores
  what they made wherever the user reads it;
- ``admit(queue, job)``: the queueing policy. Called under the lock, it puts ``job`` into
  ``queue`` and returns the jobs it took out unrun (a newer request replacing an older one,
  the oldest dropped over a cap); :meth:`Worker.submit` hands those back to the caller;
- ``batch``: how many queued jobs one call of ``work`` gets (None: every queued one).

Used by :class:`curve_animator.loading.Loader` (one job at a time, only the newest ``set``
kept) and :class:`particle_sim.viewer.layers.Layers` (every queued message at once, the
oldest dropped over a cap).
"""

import sys
import threading
import traceback
from collections import deque
from typing import Callable, Deque, Generic, List, Optional, Sequence, TypeVar

J = TypeVar('J')


def append(queue: Deque[J], job: J) -> List[J]:
    """The default policy: every job runs, in submit order; none is dropped."""
    queue.append(job)
    return []


def print_error(jobs: Sequence[object], error: BaseException) -> None:
    """The default ``on_error``: the traceback on stderr, as for an uncaught thread error."""
    print(f'worker: {len(jobs)} job(s) failed:', file=sys.stderr)
    traceback.print_exception(type(error), error, error.__traceback__, file=sys.stderr)


class Worker(Generic[J]):
    """A daemon thread named ``name`` that runs ``work(jobs)`` on what :meth:`submit` queued.

    Jobs run in queue order. ``on_error(jobs, exception)`` gets what ``work`` raised (in the
    worker thread); the worker then goes on with the next jobs. The thread starts with the
    first :meth:`submit`; :meth:`stop` lets the running ``work`` finish and drops the rest.
    """

    def __init__(self, work: Callable[[List[J]], None], name: str,
                 admit: Callable[[Deque[J], J], List[J]] = append,
                 batch: Optional[int] = 1,
                 on_error: Callable[[Sequence[J], BaseException], None] = print_error) -> None:
        if batch is not None and batch < 1:
            raise ValueError(f'batch must be at least 1 or None, not {batch}')
        self._work, self.name, self._admit = work, name, admit
        self._batch, self._on_error = batch, on_error
        self._cv = threading.Condition()
        self._queue: Deque[J] = deque()
        self._busy = False
        self._stop = False
        self._thread: Optional[threading.Thread] = None

    def submit(self, job: J) -> List[J]:
        """Queue ``job`` by the policy; returns the jobs the policy dropped (report them).

        After :meth:`stop` nothing is queued: ``[job]`` comes back as dropped.
        """
        with self._cv:
            if self._stop:
                return [job]
            dropped = self._admit(self._queue, job)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
                self._thread.start()
            self._cv.notify_all()
        return dropped

    def pending(self) -> bool:
        """True while a job is queued or running."""
        with self._cv:
            return bool(self._queue) or self._busy

    def wait_idle(self, timeout: Optional[float] = None) -> bool:
        """Block until nothing is queued or running, at most ``timeout`` [s]; False on timeout."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._queue and not self._busy, timeout)

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop after the running ``work`` (waits up to ``timeout`` [s]); True once it ended."""
        with self._cv:
            self._stop = True
            self._queue.clear()
            self._cv.notify_all()
            thread = self._thread
        if thread is None:
            return True
        if thread is not threading.current_thread():
            thread.join(timeout)
        return not thread.is_alive()

    def _next(self) -> Optional[List[J]]:
        """The next jobs to run, marked busy; None once stopped."""
        with self._cv:
            self._cv.wait_for(lambda: self._queue or self._stop)
            if self._stop:
                return None
            n = len(self._queue) if self._batch is None else min(self._batch, len(self._queue))
            jobs = [self._queue.popleft() for _ in range(n)]
            self._busy = True
            return jobs

    def _run(self) -> None:
        while True:
            jobs = self._next()
            if jobs is None:
                return
            try:
                self._work(jobs)
            except Exception as e:  # noqa: BLE001 - reported; the next jobs still run
                self._report(jobs, e)
            finally:
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()

    def _report(self, jobs: List[J], error: BaseException) -> None:
        try:
            self._on_error(jobs, error)
        except Exception as e:  # noqa: BLE001 - a broken reporter must not end the worker
            print_error(jobs, e)
