"""What a node says about bytes off the wire: refused messages, hot-path failures, short strings.

No ROS imports; ``warn``/``error``/``info`` are any callables taking one line of text (a
node's logger methods).

- :func:`shorten` cuts a string that came from another process (a frame id, a topic or node
  name from the graph, a parameter value) to :data:`MAX_LOGGED` characters and escapes control
  characters, before it goes into a log line or a refusal reason.
- :class:`Rejections` counts refused messages per topic (for ``/diagnostics``) and warns at
  most once per period per topic, with the count, so a flood neither floods the log nor hides.
- :class:`Failures` logs the first failure of each kind on a hot path (a step, an encode, a
  publish), counts the repeats and logs the recovery once, with how many there were.
"""

import threading
import time
from typing import Callable, Dict, Hashable, Optional

MAX_LOGGED = 120  # [characters] of a foreign string that a log line or refusal shows
WARN_PERIOD = 5.0  # [s] between two warnings about the same topic

Log = Callable[[str], None]


def shorten(text: object, limit: int = MAX_LOGGED) -> str:
    """``text`` as at most ``limit`` printable characters (then ``...`` and the full length).

    Control characters (a newline that would forge a log line, an escape sequence) are shown
    escaped, so what is logged is one line whatever was sent.
    """
    s = text if isinstance(text, str) else str(text)
    cut = s[:limit]
    if not cut.isprintable():
        cut = ''.join(c if c.isprintable() else repr(c)[1:-1] for c in cut)[:limit]
    if len(s) > limit:
        return f'{cut}... ({len(s)} characters)'
    return cut


class Throttle:
    """True at most once per ``period`` seconds for each key."""

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period, self.clock = period, clock
        self.last: Dict[Hashable, float] = {}

    def __call__(self, key: Hashable) -> bool:
        now = self.clock()
        if now - self.last.get(key, -1e18) >= self.period:
            self.last[key] = now
            return True
        return False


class Rejections:
    """Refused messages, counted per topic; a warning per topic at most every ``period`` s.

    Each warning is ``<topic>: <reason> [<n> refused on <topic> since start, <k> since the
    last warning]``, so the count survives the throttle. Thread-safe.
    """

    def __init__(self, warn: Log, period: float = WARN_PERIOD,
                 clock: Callable[[], float] = time.monotonic, verb: str = 'refused') -> None:
        self.warn, self.verb = warn, verb
        self._throttle = Throttle(period, clock)
        self._lock = threading.Lock()
        self._counts: Dict[str, int] = {}
        self._since: Dict[str, int] = {}

    def reject(self, topic: str, reason: str) -> int:
        """Count one refused message on ``topic``; returns the topic's count so far."""
        with self._lock:
            n = self._counts[topic] = self._counts.get(topic, 0) + 1
            k = self._since[topic] = self._since.get(topic, 0) + 1
            say = self._throttle(topic)
            if say:
                self._since[topic] = 0
        if say:
            self.warn(f'{topic}: {reason} [{n} {self.verb} on {topic} since start, {k} since '
                      'the last warning]')
        return n

    def counts(self) -> Dict[str, int]:
        """{topic: messages refused since start}, topics with at least one."""
        with self._lock:
            return dict(self._counts)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())


class Failures:
    """Failures on a hot path, by kind: the first is logged, repeats are counted, the first
    success after them is logged once with their number. Thread-safe.

    ``total`` counts every failure since start, ``window`` those since :meth:`take_window`
    (the diagnostics timer's one-second window).
    """

    def __init__(self, error: Log, info: Log) -> None:
        self.error, self.info = error, info
        self._lock = threading.Lock()
        self._failing: Dict[str, int] = {}  # kind -> failures since it last worked
        self._totals: Dict[str, int] = {}  # kind -> failures since start
        self.total = 0
        self.window = 0
        self.last: Optional[str] = None

    def failed(self, kind: str, what: str) -> None:
        """One failure of ``kind`` (``step``, ``resize``, ``scene``...); ``what`` says why."""
        with self._lock:
            n = self._failing[kind] = self._failing.get(kind, 0) + 1
            self._totals[kind] = self._totals.get(kind, 0) + 1
            self.total += 1
            self.window += 1
            self.last = f'{kind}: {what}'
        if n == 1:
            self.error(f'{kind} failed: {what} (logged once; repeats are counted in '
                       '/diagnostics until it works again)')

    def ok(self, kind: str) -> None:
        """``kind`` worked: if it had been failing, say so once."""
        with self._lock:
            if kind not in self._failing:  # the common case: no lock contention worth noting
                return
            n = self._failing.pop(kind)
        self.info(f'{kind} works again after {n} failure{"s" if n > 1 else ""}')

    def count(self, kind: str) -> int:
        """Failures of ``kind`` since start."""
        with self._lock:
            return self._totals.get(kind, 0)

    def failing(self) -> Dict[str, int]:
        """{kind: failures in a row} of the kinds failing now."""
        with self._lock:
            return dict(self._failing)

    def take_window(self) -> int:
        """Failures since the last call."""
        with self._lock:
            n, self.window = self.window, 0
            return n
