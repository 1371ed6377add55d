"""The simulator node's parameter table and the rules between its parameters.

Imports only the core's choices and :class:`~particle_sim.ros.spec.Spec` (no ROS), so the table
can be read and checked anywhere. The values become SimParams in
:func:`particle_sim.simulation.inputs.to_sim_params`.

Values that must agree with each other live in one parameter, so that every single set, as
``ros2 param set`` and ``ros2 param load`` send them (one parameter per call), is consistent
on its own: the spheres are ``obstacles``, a flat ``[x, y, z, radius, ...]`` list (any number
of spheres in one set, ``[]`` for none), and the lifetime range is ``lifetime_range``,
``[min, max]``. No rule spans two parameters.
"""

from typing import Any, Dict, Optional, Sequence, Tuple

from particle_sim.core.colors import COLOR_MODES
from particle_sim.core.limits import (
    BACKENDS,
    COLLISION_DETECTIONS,
    COLLISION_MODES,
    MAX_DISTANCE,
    MAX_MASS,
    MAX_SPEED,
)
from particle_sim.core.sim_params import SPHERE
from particle_sim.ros.spec import Spec

MAX_PARTICLES = 10_000_000
MIN_STEP_RATE, MAX_STEP_RATE = 0.1, 10_000.0  # [Hz]
# Every sphere costs every particle a test per step: at the default 20k particles about 40 us
# a sphere per step with discrete detection and 120 us with continuous (the project's VM,
# load 4), so 256 spheres take 10 / 30 ms of a step; 10k spheres stepped at 13 Hz.
MAX_OBSTACLES = 256
# Every coordinate and every velocity component is bounded by itself (no rule spans two
# parameters): positions by the scene's own limit, velocities by the speed clip.
POSITION: Dict[str, Any] = dict(
    lo=-MAX_DISTANCE, hi=MAX_DISTANCE, units='m',
    limits_reason=f'coordinates are within {MAX_DISTANCE:g} m of the origin, as far_distance '
    'is, so every distance and sum stays finite')
VELOCITY: Dict[str, Any] = dict(
    lo=-MAX_SPEED, hi=MAX_SPEED, units='m/s',
    limits_reason=f'{MAX_SPEED:g} m/s per axis is the speed clip of the physics')


def check_obstacles(values: Sequence[float]) -> Optional[str]:
    """``obstacles`` holds whole spheres, at most :data:`MAX_OBSTACLES`, each radius > 0; a
    reason or None."""
    if len(values) % SPHERE:
        return (f'obstacles must hold 4 values per sphere (x, y, z, radius): got '
                f'{len(values)} values, {len(values) // SPHERE} spheres and '
                f'{len(values) % SPHERE} left over')
    if len(values) // SPHERE > MAX_OBSTACLES:
        return (f'obstacles: {len(values) // SPHERE} spheres, more than the {MAX_OBSTACLES} '
                'the simulator takes (each sphere costs every particle a test per step)')
    for i, r in enumerate(list(values)[SPHERE - 1::SPHERE]):
        if not r > 0:
            return f'obstacles: sphere {i} (values {SPHERE * i}..{SPHERE * i + 3}) has ' \
                f'radius {r}; it must be > 0'
    return None


def check_range(values: Sequence[int]) -> Optional[str]:
    """``[min, max]`` with min <= max."""
    lo, hi = values
    return None if lo <= hi else f'lifetime_range must be [min, max] with min <= max, got ' \
        f'[{lo}, {hi}]'


SPECS: Tuple[Spec, ...] = (
    Spec('dt', float, 0.01666, 'Delta, the physics step length.', lo=0.0, hi=1.0,
         positive=True, units='s'),
    Spec('restitution', float, 0.6, 'c: share of the normal speed kept after a bounce.',
         lo=0.0, hi=1.0),
    Spec('wind', 'double[]', [0.4, 0.0, 0.0], 'v_wind, the wind velocity (x, y, z).',
         length=3, **VELOCITY),
    Spec('k1', float, 6.0, 'Attractor strength.', lo=0.0, hi=1e6, units='m^3/s^2'),
    Spec('k2', float, 0.25, 'Viscous drag coefficient.', lo=0.0, hi=1e6, units='kg/s'),
    Spec('particle_count', int, 20000, 'Number of live particles; changes grow or shrink the '
         'pool without a restart.', lo=1, hi=MAX_PARTICLES),
    Spec('seed', int, 1, 'Random seed of the particle system.', lo=0, hi=2**31 - 1,
         read_only=True),
    Spec('mass_mean', float, 1.0, 'Mean mass of new particles.', lo=0.0, hi=MAX_MASS,
         positive=True, units='kg'),
    Spec('mass_spread', float, 0.3, 'New masses are uniform in mean +- spread.', lo=0.0,
         hi=1e6, units='kg'),
    Spec('ejection_velocity', 'double[]', [2.5, 0.0, 3.5], 'Mean ejection velocity (x, y, z).',
         length=3, **VELOCITY),
    Spec('ejection_spread', float, 0.8, 'Standard deviation of the ejection velocity, per '
         'axis.', lo=0.0, hi=1e4, units='m/s'),
    Spec('lifetime_range', 'integer[]', [120, 480], 'Shortest and longest lifetime of a new '
         'particle, [min, max]; lifetimes are uniform in between.', lo=1, hi=10**9, length=2,
         units='steps', rule=check_range,
         constraints='Two integers [min, max], 1 <= min <= max <= 1000000000.'),
    Spec('emitter_position', 'double[]', [-3.0, 0.0, 0.3], 'Where particles (re)spawn.',
         length=3, **POSITION),
    Spec('attractor_position', 'double[]', [1.5, 0.0, 2.5], 'Position of the attractor.',
         length=3, **POSITION),
    Spec('scene_center', 'double[]', [0.0, 0.0, 0.0], 'Centre that far_distance is measured '
         'from.', length=3, **POSITION),
    Spec('capture_radius', float, 0.12, 'Respawn a particle this close to the attractor.',
         lo=0.0, hi=1e4, units='m'),
    Spec('far_distance', float, 25.0, 'Respawn a particle this far from scene_center.',
         lo=0.0, hi=MAX_DISTANCE, positive=True, units='m'),
    Spec('obstacles', 'double[]', [], 'Spherical obstacles, a flat list of x, y, z, radius '
         'per sphere; [] for none.', rule=check_obstacles, **POSITION,
         constraints='4 finite values per sphere (x, y, z, radius), each radius > 0; '
         f'at most {MAX_OBSTACLES} spheres; every value within +-{MAX_DISTANCE:g}.'),
    Spec('collision_mode', str, 'push_out', 'Collision response.', choices=COLLISION_MODES),
    Spec('collision_detection', str, 'discrete', 'Collision test: after the step, or swept '
         'along the segment.', choices=COLLISION_DETECTIONS),
    Spec('backend', str, 'auto', 'Physics backend (auto picks numba when installed).',
         choices=BACKENDS, read_only=True),
    Spec('step_rate', float, 60.0, 'Steps per second of wall-clock (steady) time.',
         lo=MIN_STEP_RATE, hi=MAX_STEP_RATE, units='Hz',
         limits_reason=f'slower than {MIN_STEP_RATE:g} Hz a step waits over '
         f'{1 / MIN_STEP_RATE:g} s (use paused and ~/step to go step by step); '
         f'{MAX_STEP_RATE:g} Hz is as fast as it can'),
    Spec('color_mode', str, 'age', 'What the segment colour shows.', choices=COLOR_MODES),
    Spec('line_width', float, 0.02, 'Width of the drawn segments (scale.x).', lo=0.0, hi=10.0,
         positive=True, units='m'),
    Spec('frame_id', str, 'map', 'Frame of every published marker.'),
    Spec('paused', bool, False, 'Stop stepping; the last frame is republished twice a second '
         'so viewers keep showing it.'),
    # What the ~/burst service fires (std_srvs/Trigger carries no arguments); the rules against
    # the rest of the scene (count <= particle_count, the point within far_distance of
    # scene_center) are checked when it fires, so each parameter can be set on its own.
    Spec('burst_count', int, 2000, '~/burst respawns this many of the oldest particles (at '
         'most particle_count when it fires).', lo=1, hi=MAX_PARTICLES),
    Spec('burst_position', 'double[]', [0.0, 0.0, 3.0], 'Where ~/burst respawns them (x, y, '
         'z), within far_distance of scene_center when it fires.', length=3, **POSITION),
    Spec('burst_velocity', 'double[]', [0.0, 0.0, 3.0], 'Mean velocity of the burst particles '
         '(x, y, z).', length=3, **VELOCITY),
    Spec('burst_spread', float, 1.5, 'Standard deviation of the burst velocity, per axis.',
         lo=0.0, hi=1e4, units='m/s'),
)


# Parameters of earlier versions, and what replaced them (a start-up with one is refused).
REPLACED = {'obstacle_centers': 'obstacles', 'obstacle_radii': 'obstacles',
            'lifetime_min': 'lifetime_range', 'lifetime_max': 'lifetime_range'}
