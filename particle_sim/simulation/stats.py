"""The simulator's per-window statistics and the status they add up to. No ROS imports.

The stepper adds into a :class:`Window`; the diagnostics timer swaps it for a fresh one once a
second and turns it into a :class:`Report` (level, message, key/value pairs).
"""

import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, NamedTuple, Optional, Tuple


@dataclass
class Window:
    """Sums over one diagnostics window; times in ms, ``t0`` [s] on the monotonic clock."""

    t0: float = field(default_factory=time.monotonic)
    steps: int = 0
    respawns: int = 0
    dropped: int = 0
    setpoints: int = 0
    step_ms: float = 0.0
    encode_ms: float = 0.0
    wait_ms: float = 0.0
    publish_ms: float = 0.0
    max_ms: float = 0.0


class Report(NamedTuple):
    """A status: ``level`` is ``ok``, ``warn`` or ``error``; ``values`` are (key, value)
    pairs."""

    level: str
    message: str
    values: List[Tuple[str, Any]]


def report(w: Window, now: float, *, target: float, send_ms: float, count: int,
           subscribers: int, backend: str, dropped_total: int, steps_total: int,
           step: int = 0, failures: int = 0, failures_total: int = 0,
           failing: Optional[Dict[str, int]] = None,
           requested: Optional[int] = None) -> Report:
    """The status of window ``w`` ending at ``now`` [s]; ``target`` the step rate [Hz],
    ``send_ms`` the sender thread's mean publish time; ``steps_total`` every step the node
    made, ``step`` the simulation's step since its start or last reset; ``failures`` in this
    window and since start, ``failing`` the kinds failing now (kind -> failures in a row);
    ``requested`` the particle_count parameter (``count`` is what the pool holds)."""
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
    return Report(level, message, [
        ('particle_count', count),
        ('particle_count_requested', count if requested is None else requested),
        ('segment_subscribers', subscribers),
        ('step_rate_target_hz', f'{target:g}'),
        ('step_rate_hz', f'{rate:.2f}'),
        ('step_ms', f'{w.step_ms / n:.3f}'),
        ('encode_ms', f'{w.encode_ms / n:.3f}'),
        ('publish_ms', f'{send_ms + w.publish_ms / n:.3f}'),
        ('sender_wait_ms', f'{w.wait_ms / n:.3f}'),
        ('max_step_total_ms', f'{w.max_ms:.3f}'),
        ('respawns_per_s', f'{w.respawns / elapsed:.1f}'),
        ('setpoints_per_s', f'{w.setpoints / elapsed:.1f}'),
        ('backend', backend),
        ('dropped_steps', w.dropped),
        ('dropped_steps_total', dropped_total),
        ('steps_total', steps_total),
        ('step', step),
        ('failures', failures),
        ('failures_total', failures_total),
    ])
