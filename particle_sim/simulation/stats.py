"""The simulator's per-window statistics and the status they add up to. No ROS imports.

The stepper adds into a :class:`Window`; the diagnostics timer swaps it for a fresh one once a
second and turns it into a :class:`Report` (level, message, key/value pairs).
"""

import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, NamedTuple, Optional, Tuple


@dataclass
class Window:
    """Sums over one diagnostics window; times in ms, ``t0`` [s] on the monotonic clock and
    ``cpu0`` [s] the process's CPU time (all threads) when it opened."""

    t0: float = field(default_factory=time.monotonic)
    cpu0: float = field(default_factory=time.process_time)
    steps: int = 0
    respawns: int = 0
    dropped: int = 0
    setpoints: int = 0
    step_ms: float = 0.0
    encode_ms: float = 0.0
    wait_ms: float = 0.0
    publish_ms: float = 0.0
    max_ms: float = 0.0


class TopicReport(NamedTuple):
    """One particle topic over the window: ``stats`` is its pipe's
    :class:`~particle_sim.transport.frame_pipe.PipeStats`; ``failures`` (key, total) pairs."""

    name: str
    subscribers: int
    stats: Any
    fill_ms: float  # mean time to fill one frame (colours, encoding)
    clamped: int
    failures: List[Tuple[str, int]]

    @property
    def prefix(self) -> str:
        """``segments`` or ``cloud``: the last part of the topic name, for the keys."""
        return self.name.rsplit('/', 1)[-1]


class Report(NamedTuple):
    """A status: ``level`` is ``ok``, ``warn`` or ``error``; ``values`` are (key, value)
    pairs."""

    level: str
    message: str
    values: List[Tuple[str, Any]]


def _topic_values(t: TopicReport, elapsed: float) -> List[Tuple[str, Any]]:
    p, s = t.prefix, t.stats
    out: List[Tuple[str, Any]] = [
        (f'{p}_subscribers', t.subscribers),
        (f'{p}_frames_per_s', f'{s.sent / elapsed:.1f}'),
        (f'{p}_fill_ms', f'{t.fill_ms:.3f}'),
        (f'{p}_publish_ms', f'{s.send_ms:.3f}'),
        (f'{p}_superseded', s.superseded),
        (f'{p}_skipped', s.skipped),
    ]
    out += [(f'{p}_{key}', total) for key, total in t.failures]
    if p == 'cloud':
        out.append((f'{p}_clamped_total', t.clamped))
    return out


def report(w: Window, now: float, *, target: float, topics: List[TopicReport], count: int,
           backend: str, dropped_total: int, steps_total: int, step: int = 0,
           failures: int = 0, failures_total: int = 0,
           failing: Optional[Dict[str, int]] = None,
           requested: Optional[int] = None) -> Report:
    """The status of window ``w`` ending at ``now`` [s]; ``target`` the step rate [Hz],
    ``topics`` the particle topics' windows; ``steps_total`` every step the node made,
    ``step`` the simulation's step since its start or last reset; ``failures`` in this
    window and since start, ``failing`` the kinds failing now (kind -> failures in a row, a
    topic's stages among them); ``requested`` the particle_count parameter (``count`` is what
    the pool holds)."""
    elapsed = max(now - w.t0, 1e-9)
    n = max(w.steps, 1)
    rate = w.steps / elapsed
    level, message = 'ok', f'stepping at {rate:.1f} Hz'
    # Below 2 steps per window the achieved rate says nothing: judge only drops then.
    if w.dropped or (target * elapsed >= 2 and rate < 0.9 * target):
        level = 'warn'
        message += f' (target {target:g} Hz, {w.dropped} steps dropped)'
    failing = failing or {}
    if failing:
        level = 'error'
        message += '; failing: ' + ', '.join(f'{k} ({n} in a row)' for k, n in failing.items())
    send_ms = max((t.stats.send_ms for t in topics), default=0.0)
    cpu = time.process_time() - w.cpu0  # [s] every thread: stepper, kernels, senders, executor
    values: List[Tuple[str, Any]] = [
        ('particle_count', count),
        ('particle_count_requested', count if requested is None else requested),
        ('step_rate_target_hz', f'{target:g}'),
        ('step_rate_hz', f'{rate:.2f}'),
        ('step_ms', f'{w.step_ms / n:.3f}'),
        ('encode_ms', f'{w.encode_ms / n:.3f}'),
        ('publish_ms', f'{send_ms + w.publish_ms / n:.3f}'),
        ('sender_wait_ms', f'{w.wait_ms / n:.3f}'),
        ('max_step_total_ms', f'{w.max_ms:.3f}'),
        ('cpu_percent', f'{100.0 * cpu / elapsed:.1f}'),
        ('cpu_ms_per_step', f'{1e3 * cpu / n:.3f}'),
        ('respawns_per_s', f'{w.respawns / elapsed:.1f}'),
        ('setpoints_per_s', f'{w.setpoints / elapsed:.1f}'),
        ('backend', backend),
        ('dropped_steps', w.dropped),
        ('dropped_steps_total', dropped_total),
        ('steps_total', steps_total),
        ('step', step),
        ('failures', failures),
        ('failures_total', failures_total),
    ]
    for t in topics:
        values += _topic_values(t, elapsed)
    return Report(level, message, values)
