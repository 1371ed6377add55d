"""The fused, parallel numba kernel for :meth:`particle_sim.core.system.ParticleSystem.step`.

It performs exactly the numpy reference's integrate, collide and respawn test, one particle per
loop iteration, in one pass over memory. Respawning itself (random draws) stays in numpy, so
both backends share one random stream and agree to float tolerance. Importing this module
raises ImportError when numba is missing, which selects the numpy backend.
"""

import math
from typing import TYPE_CHECKING, Any, Tuple

import numba
import numpy as np

from particle_sim.core.colors_numba import NO_COLOR, UNIFORM, row
from particle_sim.core.limits import MAX_ACCEL, MAX_SPEED, MIN_R2, PUSH_OUT
from particle_sim.core.quantize_numba import pack

if TYPE_CHECKING:  # only for the annotation: the kernel imports only the limits, pack and row
    from particle_sim.core.sim_params import SimParams


@numba.njit(inline='always')
def _bounce(vx: float, vy: float, vz: float, nx: float, ny: float, nz: float,
            rest: float) -> Tuple[float, float, float]:
    vn = vx * nx + vy * ny + vz * nz
    if vn < 0.0:
        s = (1.0 + rest) * vn
        return vx - s * nx, vy - s * ny, vz - s * nz
    return vx, vy, vz


@numba.njit(inline='always')
def _advance(i: int, x: np.ndarray, v: np.ndarray, m: np.ndarray, life: np.ndarray,
             flags: np.ndarray, dt: float, k1: float, k2: float, wind: np.ndarray,
             att: np.ndarray, center: np.ndarray, far2: float, cap2: float, rest: float,
             centers: np.ndarray, radii: np.ndarray, push_out: bool,
             continuous: bool) -> Tuple[float, float, float, float, float, float]:
    """Step particle i in place (x, v, life, flags); its segment (start, end) [m]."""
    ns = radii.shape[0]
    x0, y0, z0 = x[0, i], x[1, i], x[2, i]
    vx, vy, vz = v[0, i], v[1, i], v[2, i]
    mi = m[i]
    # forces into an accumulator, as in the numpy reference
    dx, dy, dz = att[0] - x0, att[1] - y0, att[2] - z0
    r2 = max(dx * dx + dy * dy + dz * dz, MIN_R2)
    inv_r = 1.0 / math.sqrt(r2)
    s = mi * min(k1 * inv_r * inv_r, MAX_ACCEL) * inv_r
    k = min(k2, mi * (1.0 / dt))
    fx = s * dx - k * (vx - wind[0])
    fy = s * dy - k * (vy - wind[1])
    fz = s * dz - k * (vz - wind[2])
    # explicit Euler from the old state
    x1, y1, z1 = x0 + dt * vx, y0 + dt * vy, z0 + dt * vz
    h = dt / mi
    vx = min(max(vx + h * fx, -MAX_SPEED), MAX_SPEED)
    vy = min(max(vy + h * fy, -MAX_SPEED), MAX_SPEED)
    vz = min(max(vz + h * fz, -MAX_SPEED), MAX_SPEED)
    if continuous and ns > 0:
        ex, ey, ez = x1 - x0, y1 - y0, z1 - z0
        a = ex * ex + ey * ey + ez * ez
        best = np.inf
        hit = -1
        if a > 0.0:
            for j in range(ns):
                fx0, fy0, fz0 = x0 - centers[j, 0], y0 - centers[j, 1], z0 - centers[j, 2]
                b = fx0 * ex + fy0 * ey + fz0 * ez
                cc = fx0 * fx0 + fy0 * fy0 + fz0 * fz0 - radii[j] * radii[j]
                disc = b * b - a * cc
                if cc >= 0.0 and disc >= 0.0 and b < 0.0:
                    t = (-b - math.sqrt(disc)) / a
                    if t <= 1.0 and t < best:
                        best = t
                        hit = j
        if hit >= 0:
            r = radii[hit]
            nx = (x0 + best * ex - centers[hit, 0]) / r
            ny = (y0 + best * ey - centers[hit, 1]) / r
            nz = (z0 + best * ez - centers[hit, 2]) / r
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            nx, ny, nz = nx / nn, ny / nn, nz / nn
            vx, vy, vz = _bounce(vx, vy, vz, nx, ny, nz, rest)
            q = r * (1.0 + PUSH_OUT)
            x1, y1, z1 = centers[hit, 0] + nx * q, centers[hit, 1] + ny * q, \
                centers[hit, 2] + nz * q
    for j in range(ns):
        ddx, ddy, ddz = x1 - centers[j, 0], y1 - centers[j, 1], z1 - centers[j, 2]
        d2 = ddx * ddx + ddy * ddy + ddz * ddz
        r = radii[j]
        if d2 < r * r:
            dist = math.sqrt(d2)
            if dist > 0.0:
                nx, ny, nz = ddx / dist, ddy / dist, ddz / dist
            else:
                nx, ny, nz = 0.0, 0.0, 1.0
            vx, vy, vz = _bounce(vx, vy, vz, nx, ny, nz, rest)
            if push_out:
                q = r * (1.0 + PUSH_OUT)
                x1, y1, z1 = centers[j, 0] + nx * q, centers[j, 1] + ny * q, \
                    centers[j, 2] + nz * q
    x[0, i], x[1, i], x[2, i] = x1, y1, z1
    v[0, i], v[1, i], v[2, i] = vx, vy, vz
    life[i] -= 1
    cx, cy, cz = x1 - center[0], y1 - center[1], z1 - center[2]
    ax, ay, az = x1 - att[0], y1 - att[1], z1 - att[2]
    flags[i] = (life[i] <= 0 or cx * cx + cy * cy + cz * cz > far2
                or ax * ax + ay * ay + az * az < cap2)
    return x0, y0, z0, x1, y1, z1


@numba.njit(parallel=True, error_model='numpy', fastmath=True, nogil=True, cache=True)
def _kernel(seg: np.ndarray, x: np.ndarray, v: np.ndarray, m: np.ndarray, life: np.ndarray,
            flags: np.ndarray, dt: float, k1: float, k2: float, wind: np.ndarray,
            att: np.ndarray, center: np.ndarray, far2: float, cap2: float, rest: float,
            centers: np.ndarray, radii: np.ndarray, push_out: bool, continuous: bool) -> None:
    for i in numba.prange(seg.shape[0]):
        x0, y0, z0, x1, y1, z1 = _advance(i, x, v, m, life, flags, dt, k1, k2, wind, att,
                                          center, far2, cap2, rest, centers, radii, push_out,
                                          continuous)
        seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2] = x0, y0, z0
        seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2] = x1, y1, z1


@numba.njit(parallel=True, error_model='numpy', fastmath=True, nogil=True, cache=True)
def _kernel_compact(head: np.ndarray, disp: np.ndarray, inv_quantum: float, disp_max: float,
                    x: np.ndarray, v: np.ndarray, m: np.ndarray, life: np.ndarray,
                    flags: np.ndarray, dt: float, k1: float, k2: float, wind: np.ndarray,
                    att: np.ndarray, center: np.ndarray, far2: float, cap2: float, rest: float,
                    centers: np.ndarray, radii: np.ndarray, push_out: bool,
                    continuous: bool, rgb: np.ndarray, mode: int, born: np.ndarray,
                    steps: int, scale: np.float32, lo: np.float32, span: np.float32,
                    top: np.float32, lut: np.ndarray, uniform: np.uint32) -> int:
    clamped = 0
    last = lut.shape[0] - 1
    for i in numba.prange(head.shape[0]):
        x0, y0, z0, x1, y1, z1 = _advance(i, x, v, m, life, flags, dt, k1, k2, wind, att,
                                          center, far2, cap2, rest, centers, radii, push_out,
                                          continuous)
        c = pack(i, head, disp, x0, y0, z0, x1, y1, z1, inv_quantum, disp_max)
        if not flags[i]:  # a particle respawning is placed again, and counted then
            clamped += c
        if mode >= 0:  # the packed colour of the state after the step (respawns: again)
            r = row(mode, steps - born[i], life[i], v[0, i], v[1, i], v[2, i], m[i], scale, lo,
                    span, top)
            rgb[i] = lut[min(max(r, 0), last)]
        elif mode == UNIFORM:  # (NO_COLOR: the colours are not written)
            rgb[i] = uniform
    return clamped


def _params(p: 'SimParams') -> Tuple[Any, ...]:
    return (float(p.dt), float(p.k1), float(p.k2), p.wind, p.attractor, p.scene_center,
            float(p.far_distance) ** 2, float(p.capture_radius) ** 2, float(p.restitution),
            p.obstacle_centers, p.obstacle_radii, p.collision_mode == 'push_out',
            p.collision_detection == 'continuous')


def step_kernel(seg: np.ndarray, x: np.ndarray, v: np.ndarray, m: np.ndarray, life: np.ndarray,
                flags: np.ndarray, p: 'SimParams') -> None:
    """One step in place: seg (N, 2, 3) written, x and v (3, N), m, life, flags (N,)."""
    _kernel(seg, x, v, m, life, flags, *_params(p))


NO_PAINT = (np.zeros(0, np.uint32), NO_COLOR, np.zeros(0, np.int64), 0, np.float32(1.0),
            np.float32(0.0), np.float32(1.0), np.float32(1.0), np.zeros(1, np.uint32),
            np.uint32(0))


def step_kernel_compact(head: np.ndarray, disp: np.ndarray, inv_quantum: float,
                        disp_max: float, x: np.ndarray, v: np.ndarray, m: np.ndarray,
                        life: np.ndarray, flags: np.ndarray, p: 'SimParams',
                        paint: Tuple[Any, ...] = NO_PAINT) -> int:
    """One step in place that writes each segment in the compact form of core/quantize.py,
    float32 ``head`` (N, 3) [m] and int16 ``disp`` (N, 3) [quanta] (views of any strides,
    such as a cloud frame's fields), instead of (N, 2, 3) float64 segments: the same bytes as
    :func:`step_kernel` followed by the cloud encode, in one pass (at 1M particles, 30 MB
    less written and 48 MB less read per step). ``paint`` (core/colors.py's
    ``Paint.kernel_args``) also writes each packed colour of the new state in the same pass.
    Returns how many displacements were scaled down to fit, among the particles not flagged
    for respawn."""
    return int(_kernel_compact(head, disp, inv_quantum, disp_max, x, v, m, life, flags,
                               *_params(p), *paint))
