"""What a setpoint may be, and the scene bound it shares with ``~/burst``. No ROS imports.

The rule (docs/simulator.md, "Setpoints"): every value finite; a position (emitter, attractor)
within the scene bound, ``far_distance`` of ``scene_center`` (a particle farther away is
respawned at once, so nothing outside can be drawn or reached); a mean ejection velocity no
faster than :data:`~particle_sim.core.limits.MAX_SPEED`, the speed clip; a mean mass in
(0, :data:`~particle_sim.core.limits.MAX_MASS`] kg, the range of ``mass_mean``. A setpoint
that breaks it is refused whole, never clamped.
"""

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from particle_sim.core.limits import MAX_MASS, MAX_SPEED
from particle_sim.core.sim_params import SimParams

POSITIONS = ('emitter', 'attractor')


def _fmt(v: ArrayLike) -> str:
    return '(' + ', '.join(f'{float(x):.6g}' for x in np.asarray(v).reshape(-1)) + ')'


def outside_scene(name: str, position: ArrayLike, params: SimParams) -> Optional[str]:
    """Why ``position`` (3,) [m] is outside the scene bound, or None."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1)
    dist = math.hypot(*(pos - params.scene_center))  # no overflow at 1e308, as norm has
    if dist > params.far_distance:
        return (f'{name} {_fmt(pos)} is {dist:.6g} m from scene_center '
                f'{_fmt(params.scene_center)}, beyond the scene bound far_distance = '
                f'{params.far_distance:g} m')
    return None


def setpoint_problem(key: str, value: object, params: SimParams) -> Optional[str]:
    """None when setpoint ``key`` (emitter, attractor, ejection: 3 values; mass: 1) may be
    applied to a scene with ``params``; else the reason."""
    if key == 'mass':
        m = float(value)  # type: ignore[arg-type]
        if not math.isfinite(m) or m <= 0 or m > MAX_MASS:
            return f'mass {m:.6g} kg is not in (0, {MAX_MASS:g}]'
        return None
    vec = np.asarray(value, dtype=np.float64).reshape(-1)
    if not np.isfinite(vec).all():
        return f'{key} {_fmt(vec)} is not finite'
    if key in POSITIONS:
        return outside_scene(key, vec, params)
    speed = math.hypot(*vec)
    if speed > MAX_SPEED:
        return f'{key} {_fmt(vec)} is {speed:.6g} m/s, faster than {MAX_SPEED:g} m/s'
    return None
