"""What the simulator steps with: the latest parameters and setpoints, merged into SimParams.

The executor thread writes (parameter sets through the node's post-set callback, setpoints as
they arrive); the stepper takes the merged :class:`~particle_sim.core.sim_params.SimParams` at
the start of its next step. Only the latest value of each input is kept, so a setpoint storm
cannot queue up work for the stepper. No ROS imports.
"""

import threading
import time
from typing import Any, Dict, Mapping, Optional, Tuple

from particle_sim.core.sim_params import SimParams, spheres

# setpoint topic key -> (the parameter it overrides, the SimParams field it sets)
SETPOINTS = {'emitter': ('emitter_position', 'emitter'),
             'attractor': ('attractor_position', 'attractor'),
             'mass': ('mass_mean', 'mass_mean'),
             'ejection': ('ejection_velocity', 'ejection_velocity')}
# Parameters drawn in scene/markers: a change republishes it.
SCENE_NAMES = frozenset(('emitter_position', 'attractor_position', 'obstacles', 'wind',
                         'capture_radius', 'scene_center', 'frame_id'))
SETPOINT_MIN_GAP = 0.001  # [s] setpoints closer than this are followed by a nap


def to_sim_params(v: Mapping[str, Any]) -> SimParams:
    """A :class:`SimParams` from the simulator's parameter values ``v`` (raises ValueError)."""
    centers, radii = spheres(v['obstacles'])
    return SimParams(
        dt=v['dt'], k1=v['k1'], k2=v['k2'], wind=v['wind'], restitution=v['restitution'],
        emitter=v['emitter_position'], attractor=v['attractor_position'],
        scene_center=v['scene_center'], capture_radius=v['capture_radius'],
        far_distance=v['far_distance'], mass_mean=v['mass_mean'],
        mass_spread=v['mass_spread'], ejection_velocity=v['ejection_velocity'],
        ejection_spread=v['ejection_spread'], lifetime_min=v['lifetime_range'][0],
        lifetime_max=v['lifetime_range'][1], obstacle_centers=centers, obstacle_radii=radii,
        collision_mode=v['collision_mode'], collision_detection=v['collision_detection'])


class Inputs:
    """The latest parameter values and setpoints; :meth:`take` merges them for a step.

    ``live`` is the parameter dict the stepper reads (rate, count, colours, frame, paused);
    ``base`` the SimParams of the parameters alone. Building one raises ValueError.
    ``nap_in_storms`` makes :meth:`set_setpoint` nap in a storm (see :meth:`_pace`): for an
    executor that takes one message per wait (rclpy's SingleThreadedExecutor). An executor
    that queues every arrival as an event (the EventsExecutor) must not nap: its queue would
    grow by nine events in ten and starve its timers.
    """

    def __init__(self, values: Mapping[str, Any], nap_in_storms: bool = True) -> None:
        self.nap_in_storms = nap_in_storms
        self._lock = threading.Lock()
        self.base = to_sim_params(values)
        self.live: Dict[str, Any] = dict(values)
        self._overrides: Dict[str, Any] = {}  # setpoint key -> latest value
        self._dirty = False  # parameters or setpoints changed since the last take
        self._scene_dirty = True
        self._last_setpoint = 0.0

    def set_parameters(self, values: Mapping[str, Any], changed: Mapping[str, Any],
                       base: Optional[SimParams] = None) -> None:
        """New parameter values (already validated); ``changed`` names what the set touched;
        ``base``, when given, is ``to_sim_params(values)`` already built."""
        if base is None:
            base = to_sim_params(values)
        with self._lock:
            self.base = base
            self.live = dict(values)
            # A parameter set of a value a setpoint overrides takes over again.
            for key, (name, _) in SETPOINTS.items():
                if name in changed:
                    self._overrides.pop(key, None)
            self._dirty = True
            if SCENE_NAMES.intersection(changed):
                self._scene_dirty = True

    def set_setpoint(self, key: str, value: Any) -> None:
        """The newest value of setpoint ``key`` (a position (3,) [m], a mass [kg] ...)."""
        with self._lock:
            self._overrides[key] = value
            self._dirty = True
            self._scene_dirty |= key in ('emitter', 'attractor')  # the scene shows them
        if self.nap_in_storms:
            self._pace()

    def _pace(self) -> None:
        """In a storm (> 1 kHz) nap after each setpoint: only the latest matters, and the nap
        frees the GIL and a core for the stepper. Ordinary rates never wait."""
        now = time.monotonic()
        if now - self._last_setpoint < SETPOINT_MIN_GAP:
            time.sleep(SETPOINT_MIN_GAP)
        self._last_setpoint = now

    def take(self) -> Optional[Tuple[SimParams, bool]]:
        """(params with the setpoints applied, whether the scene changed), or None when
        nothing changed since the last call."""
        with self._lock:
            if not self._dirty and not self._scene_dirty:
                return None
            base, over = self.base, dict(self._overrides)
            scene, self._dirty, self._scene_dirty = self._scene_dirty, False, False
        changes = {SETPOINTS[key][1]: value for key, value in over.items()}
        return (base.replace(**changes) if changes else base), scene
