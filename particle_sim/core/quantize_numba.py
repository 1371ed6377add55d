"""The numba kernels of :mod:`particle_sim.core.quantize`: one point, and one parallel pass.

Same arithmetic as the numpy reference (:func:`~particle_sim.core.quantize.quantize`), without
fastmath so that both give the same bytes; the quantum and the range come in as arguments (this
module imports nothing of the package). :func:`pack` is one point, also called by the physics
kernel when it writes a step straight into a cloud frame (core/kernel_numba.py): it is a
function of its own, compiled without fastmath, so that the caller's fastmath flags do not
reach it and both paths give the same bytes. Importing this module raises ImportError when
numba is missing (the numpy path is used then).
"""

import numba
import numpy as np


@numba.njit(nogil=True, cache=True)
def pack(i: int, head: np.ndarray, disp: np.ndarray, sx: float, sy: float, sz: float,
         ex: float, ey: float, ez: float, inv_quantum: float, disp_max: float) -> int:
    """Write point i's float32 head (the end ``e``) and int16 displacement from the start
    ``s`` [m]; 1 when the displacement was scaled down to fit, else 0."""
    hx, hy, hz = np.float32(ex), np.float32(ey), np.float32(ez)
    head[i, 0], head[i, 1], head[i, 2] = hx, hy, hz
    dx = np.rint((np.float64(hx) - sx) * inv_quantum)
    dy = np.rint((np.float64(hy) - sy) * inv_quantum)
    dz = np.rint((np.float64(hz) - sz) * inv_quantum)
    m = max(abs(dx), abs(dy), abs(dz))
    clamped = 0
    if m > disp_max:
        s = disp_max / m
        dx, dy, dz = np.rint(dx * s), np.rint(dy * s), np.rint(dz * s)
        clamped = 1
    disp[i, 0], disp[i, 1], disp[i, 2] = np.int16(dx), np.int16(dy), np.int16(dz)
    return clamped


@numba.njit(inline='always')
def _color(i: int, rgb: np.ndarray, rows: np.ndarray, lut: np.ndarray, uniform: np.uint32,
           colored: bool) -> None:
    if colored:
        rgb[i] = lut[min(max(rows[i], 0), lut.shape[0] - 1)]
    else:
        rgb[i] = uniform


@numba.njit(parallel=True, nogil=True, cache=True)
def encode(seg: np.ndarray, head: np.ndarray, disp: np.ndarray, rgb: np.ndarray,
           rows: np.ndarray, lut: np.ndarray, uniform: np.uint32, colored: bool,
           inv_quantum: float, disp_max: float) -> int:
    clamped = 0
    for i in numba.prange(seg.shape[0]):
        clamped += pack(i, head, disp, seg[i, 0, 0], seg[i, 0, 1], seg[i, 0, 2],
                        seg[i, 1, 0], seg[i, 1, 1], seg[i, 1, 2], inv_quantum, disp_max)
        _color(i, rgb, rows, lut, uniform, colored)
    return clamped


@numba.njit(nogil=True, cache=True)
def paint(rgb: np.ndarray, rows: np.ndarray, lut: np.ndarray, uniform: np.uint32,
          colored: bool) -> None:
    # one thread (1.1 ms at 1M): as colors_numba.rows, a parallel region this small waits
    # longer for its second thread on a busy machine than it saves
    for i in range(rgb.shape[0]):
        _color(i, rgb, rows, lut, uniform, colored)
