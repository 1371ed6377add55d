"""The numba kernel of :func:`particle_sim.core.quantize.encode_points`: one parallel pass.

Same arithmetic as the numpy reference (:func:`~particle_sim.core.quantize.quantize`), without
fastmath so that both give the same bytes; the quantum and the range come in as arguments (this
module imports nothing of the package). Importing this module raises ImportError when numba
is missing (the numpy path is used then).
"""

import numba
import numpy as np


@numba.njit(parallel=True, nogil=True, cache=True)
def encode(seg: np.ndarray, head: np.ndarray, disp: np.ndarray, rgb: np.ndarray,
           rows: np.ndarray, lut: np.ndarray, uniform: np.uint32, colored: bool,
           inv_quantum: float, disp_max: float) -> int:
    n = seg.shape[0]
    top = lut.shape[0] - 1
    clamped = 0
    for i in numba.prange(n):
        hx = np.float32(seg[i, 1, 0])
        hy = np.float32(seg[i, 1, 1])
        hz = np.float32(seg[i, 1, 2])
        head[i, 0] = hx
        head[i, 1] = hy
        head[i, 2] = hz
        dx = np.rint((np.float64(hx) - seg[i, 0, 0]) * inv_quantum)
        dy = np.rint((np.float64(hy) - seg[i, 0, 1]) * inv_quantum)
        dz = np.rint((np.float64(hz) - seg[i, 0, 2]) * inv_quantum)
        m = max(abs(dx), abs(dy), abs(dz))
        if m > disp_max:
            s = disp_max / m
            dx, dy, dz = np.rint(dx * s), np.rint(dy * s), np.rint(dz * s)
            clamped += 1
        disp[i, 0] = np.int16(dx)
        disp[i, 1] = np.int16(dy)
        disp[i, 2] = np.int16(dz)
        if colored:
            rgb[i] = lut[min(max(rows[i], 0), top)]
        else:
            rgb[i] = uniform
    return clamped
