"""Setpoint messages in: parsed from raw CDR, judged by the rule, counted when refused. No ROS.

The node hands every ``setpoints/*`` message's bytes to :meth:`Intake.take` (executor
thread). A message is refused whole when its bytes are not the type's CDR (truncated,
garbage, big-endian) or its value breaks the setpoint rule
(:func:`~particle_sim.core.setpoints.setpoint_problem`: finite, within the scene bound,
mass > 0). Each refusal is counted per topic (``rejected_setpoints[setpoints/emitter]`` in
``/diagnostics``) and warned about at most every 5 s per topic with the count
(:class:`~particle_sim.wire.reports.Rejections`). A point whose ``frame_id`` is not the
simulator's is taken as ours (no TF lookup), with a throttled warning; the foreign frame name
is cut short before it is logged.
"""

from typing import Any, Callable, Dict, List, Tuple

import numpy as np

from particle_sim.core.setpoints import setpoint_problem
from particle_sim.simulation.inputs import Inputs
from particle_sim.wire.markers import CodecError
from particle_sim.wire.reports import Rejections, Throttle, shorten
from particle_sim.wire.setpoints import parse_float64, parse_point_stamped

# setpoint key -> topic (relative name, as the node subscribes)
TOPICS: Dict[str, str] = {k: f'setpoints/{k}' for k in ('emitter', 'attractor', 'mass',
                                                         'ejection')}
WARN_PERIOD = 5.0  # [s]


class Intake:
    """Judges setpoint messages and stores the good ones in ``inputs``.

    ``warn(text)`` logs a warning; ``count()`` is called for every message (good or not), the
    stepper's ``setpoints_per_s``.
    """

    def __init__(self, inputs: Inputs, warn: Callable[[str], None],
                 count: Callable[[], None] = lambda: None) -> None:
        self.inputs, self.warn, self.count = inputs, warn, count
        self.rejections = Rejections(warn, WARN_PERIOD)
        self._frame_warning = Throttle(WARN_PERIOD)

    def take(self, key: str, buf: Any) -> bool:
        """One message of setpoint ``key``; True when it was applied."""
        self.count()
        topic = TOPICS[key]
        value: Any
        try:
            if key == 'mass':
                frame_id, value = '', parse_float64(buf)
            else:
                frame_id, xyz = parse_point_stamped(buf)
                value = np.array(xyz)
        except CodecError as e:
            self.rejections.reject(topic, f'refused {len(buf)} bytes: {e}')
            return False
        problem = setpoint_problem(key, value, self.inputs.base)
        if problem is not None:
            self.rejections.reject(topic, f'refused: {problem}')
            return False
        ours = self.inputs.live['frame_id']
        if frame_id and frame_id != ours and self._frame_warning(topic):
            self.warn(f"{topic}: frame '{shorten(frame_id)}' taken as '{ours}' (no TF lookup)")
        self.inputs.set_setpoint(key, value)
        return True

    def report(self) -> List[Tuple[str, int]]:
        """(key, value) pairs for ``/diagnostics``: the total and one per topic with refusals."""
        counts = self.rejections.counts()
        return [('rejected_setpoints', sum(counts.values()))] + [
            (f'rejected_setpoints[{t}]', n) for t, n in sorted(counts.items())]
