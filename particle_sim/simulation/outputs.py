"""The simulator's particle topics as the stepper sees them: who listens, and how a frame is
filled. No ROS imports: the node hands in the pipes and the subscriber counts.

- :class:`SegmentsOutput`: ``particles/segments``, a LINE_LIST MarkerArray (80 B a particle);
  the kernel steps straight into the frame's points, then the colours are gathered in.
- :class:`CloudOutput`: ``particles/cloud``, a PointCloud2 (22 B a particle). When nobody
  takes the segments the kernel steps straight into the frame's heads, displacements and
  packed colours (``ParticleSystem.step(compact=..., paint=...)``); otherwise the
  frame is filled from the step's segments by :func:`~particle_sim.core.quantize.encode_points`
  (one pass: heads, displacements, packed colours).

Each is built only while it has subscribers (:meth:`Output.wanted`).
"""

from typing import Any, Callable, List, Optional, Tuple

import numpy as np

from particle_sim.core.colors import PACKED_LUT, PACKED_UNIFORM, colors_from_rows
from particle_sim.core.quantize import encode_points, paint_points

STAGES = ('alloc', 'encode', 'publish')  # where a topic's frame can fail: built, filled, sent


class Output:
    """One published particle topic: ``name``, its frame ``pipe`` and ``subscribers()``."""

    name = ''

    def __init__(self, pipe: Any, subscribers: Callable[[], int], name: str = '') -> None:
        self.pipe, self._subscribers = pipe, subscribers
        self.name = name or self.name
        self.count = 0  # last subscriber count seen
        self.clamped = 0  # (cloud) displacements scaled down to fit, in all
        self.fill_s = 0.0  # time spent filling frames since take_fill_ms()
        self.filled = 0

    def kind(self, stage: str) -> str:
        """The failure kind of ``stage`` (one of :data:`STAGES`) for this topic."""
        return f'{self.name} {stage}'

    def failure_totals(self, failures: Any) -> List[Tuple[str, int]]:
        """(``<stage>_failures``, total) of every stage, from a
        :class:`~particle_sim.wire.reports.Failures`."""
        return [(f'{stage}_failures', failures.count(self.kind(stage))) for stage in STAGES]

    def take_fill_ms(self) -> float:
        """Mean time [ms] to fill one frame since the last call."""
        ms = 1e3 * self.fill_s / self.filled if self.filled else 0.0
        self.fill_s, self.filled = 0.0, 0
        return ms

    def wanted(self) -> bool:
        """True while someone subscribes; when the last one leaves, the spare frames go."""
        n = self._subscribers()
        if n == 0 and self.count:
            self.pipe.drop_free()
        self.count = n
        return n > 0

    def layout(self, n: int, live: dict) -> Tuple[Any, ...]:
        raise NotImplementedError

    def needs_rows(self, frame: Any, system: Any) -> bool:
        """Whether :meth:`fill` reads the step's colour ramp rows."""
        return True

    def fill(self, frame: Any, system: Any, rows: Optional[np.ndarray],
             stamp: Tuple[int, int]) -> None:
        raise NotImplementedError


class SegmentsOutput(Output):
    """``particles/segments``: ``frame.points`` is where the kernel writes the step."""

    name = 'particles/segments'

    def layout(self, n: int, live: dict) -> Tuple[Any, ...]:
        return n, live['frame_id'], 'segments', live['line_width']

    def fill(self, frame: Any, system: Any, rows: Optional[np.ndarray],
             stamp: Tuple[int, int]) -> None:
        frame.set_stamp(*stamp)
        colors_from_rows(rows, system.count, out=frame.colors)


class CloudOutput(Output):
    """``particles/cloud``: encoded from the system's segments after the step."""

    name = 'particles/cloud'

    def layout(self, n: int, live: dict) -> Tuple[Any, ...]:
        return n, live['frame_id']

    def fill(self, frame: Any, system: Any, rows: Optional[np.ndarray],
             stamp: Tuple[int, int]) -> None:
        frame.set_stamp(*stamp)
        use_numba = system.backend == 'numba'
        if system.compact is not None and system.compact[0] is frame.head:
            self.clamped += system.clamped  # the step wrote the points (and maybe colours)
            if not self._painted(frame, system):
                paint_points(frame.rgb, rows, PACKED_LUT, PACKED_UNIFORM, use_numba)
            return
        self.clamped += encode_points(system.segments, frame.head, frame.disp, frame.rgb, rows,
                                      PACKED_LUT, PACKED_UNIFORM, use_numba)

    @staticmethod
    def compact(frame: Any) -> Tuple[np.ndarray, np.ndarray]:
        """Where a step writes straight into ``frame``: its (head, disp) fields."""
        return frame.head, frame.disp

    @staticmethod
    def _painted(frame: Any, system: Any) -> bool:
        return system.painted is not None and system.painted.rgb is frame.rgb

    def needs_rows(self, frame: Any, system: Any) -> bool:
        """False when the step already wrote this frame's colours."""
        return not self._painted(frame, system)
