"""The rules a burst request must meet, checked before any particle moves. No ROS imports.

A burst respawns the k oldest particles at one point (:meth:`ParticleSystem.burst
<particle_sim.core.system.ParticleSystem.burst>`). Each rule gives a reason a user can act on;
the simulator's ``~/burst`` service answers with it.
"""

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from particle_sim.core.setpoints import outside_scene
from particle_sim.core.sim_params import SimParams


def burst_problem(k: int, position: ArrayLike, velocity: ArrayLike, spread: float, count: int,
                  params: SimParams) -> Optional[str]:
    """None when a burst of ``k`` particles at ``position`` (3,) [m] with mean ``velocity``
    (3,) [m/s] and ``spread`` [m/s] can be made among ``count`` particles; else the reason.

    ``k`` must be in [0, count]; every value finite; the spread >= 0; the point within the
    scene bound, ``params.far_distance`` of ``params.scene_center`` (where a particle would
    not be respawned at once for being too far).
    """
    if k < 0 or k > count:
        return f'burst_count must be in [0, particle_count = {count}], got {k}'
    pos = np.asarray(position, dtype=np.float64).reshape(-1)
    vel = np.asarray(velocity, dtype=np.float64).reshape(-1)
    for name, vec in (('burst_position', pos), ('burst_velocity', vel)):
        if vec.shape != (3,):
            return f'{name} must have exactly 3 values, got {vec.size}'
        if not np.isfinite(vec).all():
            return f'{name} must be finite, got {vec.tolist()}'
    if not (np.isfinite(spread) and spread >= 0):
        return f'burst_spread must be finite and >= 0, got {spread}'
    return outside_scene('burst_position', pos, params)
