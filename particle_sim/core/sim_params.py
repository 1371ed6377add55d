"""The parameters of one step: :class:`SimParams`, frozen and checked on construction."""

import dataclasses
from dataclasses import dataclass, field
from typing import Any, List, Tuple

import numpy as np

from particle_sim.core.limits import COLLISION_DETECTIONS, COLLISION_MODES

SPHERE = 4  # values per sphere in a flat list: x, y, z [m], radius [m]


def _vec3(value: Any) -> np.ndarray:
    return np.asarray(value, dtype=np.float64).reshape(3)


def spheres(flat: Any) -> Tuple[np.ndarray, np.ndarray]:
    """A flat ``[x, y, z, r, ...]`` list (the ``obstacles`` parameter) -> (centres (M, 3) [m],
    radii (M,) [m]); its length must be a multiple of 4."""
    a = np.asarray(flat, dtype=np.float64).reshape(-1, SPHERE)
    return a[:, :3].copy(), a[:, 3].copy()


def flat_spheres(centers: Any, radii: Any) -> List[float]:
    """(centres (M, 3) [m], radii (M,) [m]) -> the flat list ``[x, y, z, r, ...]``."""
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64).reshape(-1, 1)
    return [float(x) for x in np.hstack([c, r]).ravel()]


@dataclass(frozen=True)
class SimParams:
    """Everything one step needs. Vectors are (3,) float64 [m] or [m/s]; spheres are arrays.

    ``obstacle_centers`` is (M, 3) [m] and ``obstacle_radii`` (M,) [m]; M may be 0. Any array
    field also takes a sequence, converted (and checked) on construction.
    """

    dt: float = 1.0 / 60.0  # [s]
    k1: float = 6.0  # attractor strength [m^3/s^2]
    k2: float = 0.25  # viscous drag [kg/s]
    wind: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m/s]
    restitution: float = 0.6  # c, in [0, 1]
    emitter: np.ndarray = field(default_factory=lambda: np.array([-3.0, 0.0, 0.3]))
    attractor: np.ndarray = field(default_factory=lambda: np.array([1.5, 0.0, 2.5]))
    scene_center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    capture_radius: float = 0.12  # [m]
    far_distance: float = 25.0  # [m]
    mass_mean: float = 1.0  # [kg]
    mass_spread: float = 0.3  # [kg]
    ejection_velocity: np.ndarray = field(default_factory=lambda: np.array([2.5, 0.0, 3.5]))
    ejection_spread: float = 0.8  # [m/s], standard deviation per axis
    lifetime_min: int = 120  # [steps]
    lifetime_max: int = 480  # [steps]
    obstacle_centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    obstacle_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    collision_mode: str = 'push_out'
    collision_detection: str = 'discrete'

    def __post_init__(self) -> None:
        for name in ('wind', 'emitter', 'attractor', 'scene_center', 'ejection_velocity'):
            object.__setattr__(self, name, _vec3(getattr(self, name)))
        radii = np.ascontiguousarray(self.obstacle_radii, dtype=np.float64).reshape(-1)
        centers = np.ascontiguousarray(self.obstacle_centers, dtype=np.float64).reshape(-1, 3)
        if centers.shape[0] != radii.shape[0]:
            raise ValueError(
                f'{centers.shape[0]} obstacle centres but {radii.shape[0]} obstacle radii')
        if np.any(radii <= 0):
            raise ValueError('obstacle radii must be > 0')
        if self.collision_mode not in COLLISION_MODES:
            raise ValueError(f'unknown collision_mode {self.collision_mode!r}')
        if self.collision_detection not in COLLISION_DETECTIONS:
            raise ValueError(f'unknown collision_detection {self.collision_detection!r}')
        if not self.dt > 0:
            raise ValueError('dt must be > 0')
        if self.lifetime_min < 1 or self.lifetime_min > self.lifetime_max:
            raise ValueError('need 1 <= lifetime_min <= lifetime_max')
        object.__setattr__(self, 'obstacle_radii', radii)
        object.__setattr__(self, 'obstacle_centers', centers)

    def replace(self, **changes: Any) -> 'SimParams':
        """A copy with ``changes`` applied (and checked)."""
        return dataclasses.replace(self, **changes)
