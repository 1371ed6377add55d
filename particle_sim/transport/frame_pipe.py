"""One topic's reusable frames and its sender thread: the stepper hands frames over, never waits.

No ROS imports: ``send`` is any callable taking a frame's uint8 ``buffer``, ``make(frame,
*layout)`` any function returning a frame laid out for ``layout`` (reusing ``frame`` when it
fits, building one for None), e.g. :func:`particle_sim.wire.segment_frame.reuse` or
:func:`particle_sim.wire.cloud.reuse`.

A pool of ``depth`` (3) frames: one being sent, at most one waiting, one being filled. When a
new frame is submitted while an older one still waits, the older one goes back to the pool
unsent (counted as *superseded*): the sender always sends the newest frame, and a slow send (a
slow link, a reader that stalls the transport) costs frames of this topic only, never the
stepper's time. A frame submitted with ``keep`` (the frame that shows a service request) is
never superseded. Should every frame still be in flight, :meth:`FramePipe.acquire` returns None
and the caller skips the topic for that step (counted as *skipped*).

A failure to build a frame (``MemoryError`` for a huge layout) leaves the pool as it was: the
slot is returned and the next acquire tries again.
"""

import collections
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Deque, List, Optional, Tuple

DEPTH = 3  # frames per topic: sending, waiting, filling


@dataclass
class PipeStats:
    """What a pipe did since the last :meth:`FramePipe.take_stats`; ``send_ms`` is the mean."""

    sent: int = 0
    send_ms: float = 0.0
    superseded: int = 0
    skipped: int = 0
    failed: int = 0


class FramePipe:
    """A frame pool and one sender thread; frames are sent in submit order, newest first wins.

    ``on_error(exception)`` is called (in the sender thread) for a failed send; ``on_sent()``
    after each successful one.
    """

    def __init__(self, send: Callable[[Any], None], make: Callable[..., Any],
                 on_error: Optional[Callable[[BaseException], None]] = None,
                 on_sent: Optional[Callable[[], None]] = None, depth: int = DEPTH,
                 name: str = 'frame-sender') -> None:
        self._send, self._make = send, make
        self._on_error, self._on_sent = on_error, on_sent
        self._cv = threading.Condition()
        self._free: List[Any] = [None] * depth  # None: a slot whose frame is not built yet
        self._ready: Deque[Tuple[Any, bool]] = collections.deque()
        self._stopping = False
        self._stats = PipeStats()
        self._send_s = 0.0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def acquire(self, *layout: Any) -> Any:
        """A free frame laid out for ``layout``, or None when every frame is in flight.

        Never waits. Whatever ``make`` raises is raised, with the slot back in the pool.
        """
        with self._cv:
            if not self._free:
                self._stats.skipped += 1
                return None
            slot = self._free.pop()
        try:
            return self._make(slot, *layout)
        except BaseException:
            with self._cv:
                self._free.append(slot)  # the old frame (or None): nothing leaks
            raise

    def submit(self, frame: Any, keep: bool = False) -> None:
        """Queue ``frame`` for sending; older waiting frames not marked ``keep`` go back to
        the pool unsent. It returns to the pool once sent."""
        with self._cv:
            if self._stopping:
                self._free.append(frame)
                return
            kept: Deque[Tuple[Any, bool]] = collections.deque()
            while self._ready:
                old, old_keep = self._ready.popleft()
                if old_keep:
                    kept.append((old, old_keep))
                else:
                    self._free.append(old)
                    self._stats.superseded += 1
            kept.append((frame, keep))
            self._ready = kept
            self._cv.notify()

    def release(self, frame: Any) -> None:
        """Return an acquired frame unsent."""
        with self._cv:
            self._free.append(frame)

    def drop_free(self) -> None:
        """Forget the frames that are not in flight (their memory goes back): for a topic
        nobody subscribes to any more. The slots stay, and are built again when needed."""
        with self._cv:
            self._free = [None] * len(self._free)

    @property
    def waiting(self) -> int:
        """Frames submitted and not yet taken by the sender."""
        with self._cv:
            return len(self._ready)

    def take_stats(self) -> PipeStats:
        """The counts since the last call (a fresh window starts)."""
        with self._cv:
            s, self._stats = self._stats, PipeStats()
            send_s, self._send_s = self._send_s, 0.0
        s.send_ms = 1e3 * send_s / s.sent if s.sent else 0.0
        return s

    def stop(self, timeout: float = 5.0) -> None:
        """Send what is waiting, then end the sender thread (idempotent)."""
        with self._cv:
            self._stopping = True
            self._cv.notify()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._ready and not self._stopping:
                    self._cv.wait()
                if not self._ready:
                    return
                frame, _ = self._ready.popleft()
            t0 = time.perf_counter()
            ok = False
            try:
                self._send(frame.buffer)
                ok = True
            except Exception as e:  # noqa: BLE001 - report, keep the sender alive
                if self._on_error:
                    self._on_error(e)
            dt = time.perf_counter() - t0
            with self._cv:
                if ok:
                    self._stats.sent += 1
                    self._send_s += dt
                else:
                    self._stats.failed += 1
                self._free.append(frame)
            if ok and self._on_sent:
                self._on_sent()
