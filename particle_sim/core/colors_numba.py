"""The numba kernel of :func:`particle_sim.core.colors.color_rows`: ramp rows in one pass.

The numpy path makes about ten passes over the particles (conversions, the value, the clip,
the row): 13 ms per step at 1M particles inside the simulator, as much as the cloud encode and
half the physics. This kernel does it in one pass (about 1.2 ms), with the same float32
arithmetic in the same order as the numpy reference, without fastmath, so both give the same
rows. It runs on the calling thread: two threads saved 0.2 ms on a quiet machine, but inside
the simulator at 1M particles, with the sender and a reader on the other core, the parallel
region waited for its second thread (9.5 ms a step, py-spy). Importing this module raises
ImportError when numba is missing.
"""

import numba
import numpy as np

AGE, SPEED, MASS = 0, 1, 2  # value modes (colors.COLOR_MODES without 'uniform')
UNIFORM = -1  # no value: the uniform colour (for the physics kernel's paint)
NO_COLOR = -2  # the physics kernel writes no colour


@numba.njit(nogil=True, cache=True)
def row(mode: int, age: float, life: float, vx: float, vy: float, vz: float, m: float,
        scale: np.float32, lo: np.float32, span: np.float32, top: np.float32) -> int:
    """The ramp row (0..top) of one particle; ``scale`` divides the speed, ``lo`` and ``span``
    map the mass to 0..1 (float32 each). Only the inputs of ``mode`` are read. A function of
    its own, without fastmath, also called by the physics kernel (core/kernel_numba.py), so
    both give the rows of the numpy reference."""
    one, zero, half = np.float32(1.0), np.float32(0.0), np.float32(0.5)
    if mode == AGE:
        a = np.float32(age)
        total = a + np.float32(life)
        t = a / (total if total > one else one)
    elif mode == SPEED:
        fx, fy, fz = np.float32(vx), np.float32(vy), np.float32(vz)
        t = np.sqrt(fx * fx + fy * fy + fz * fz) / scale
    else:
        t = (np.float32(m) - lo) / span
    if t != t:  # NaN: row 0, as nan_to_num
        t = zero
    t = min(max(t, zero), one)
    return np.intp(t * top + half)


@numba.njit(nogil=True, cache=True)
def rows(mode: int, age: np.ndarray, life: np.ndarray, v: np.ndarray, m: np.ndarray,
         scale: np.float32, lo: np.float32, span: np.float32, top: np.float32,
         out: np.ndarray) -> None:
    """out[i] = :func:`row` of particle i (arrays a mode does not read may be empty)."""
    for i in range(out.shape[0]):
        if mode == AGE:
            out[i] = row(mode, age[i], life[i], 0.0, 0.0, 0.0, 0.0, scale, lo, span, top)
        elif mode == SPEED:
            out[i] = row(mode, 0.0, 0.0, v[i, 0], v[i, 1], v[i, 2], 0.0, scale, lo, span, top)
        else:
            out[i] = row(mode, 0.0, 0.0, 0.0, 0.0, 0.0, m[i], scale, lo, span, top)
