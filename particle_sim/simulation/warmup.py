"""Compile the step's numba kernels before the first step, for the frame types a step meets.

Numba compiles a kernel on its first call for each argument type, and caches it on disk
(``cache=True``). In a fresh checkout that takes seconds per kernel; when it happened on the
first step that met a new subscriber (the cloud-only kernel first, the segments kernel only
when someone subscribed to the segments), that subscriber got nothing for seconds: a clean-clone
CI run recorded no segments in a recorder test (2026-12-15). :func:`warm_up` runs every kernel
once on a two-particle system with real frames (their strided views are other types than plain
arrays), so the compiles happen before the node steps. From a warm cache it takes milliseconds.
No ROS imports.
"""

import numpy as np

from particle_sim.core.colors import COLOR_MODES, PACKED_LUT, PACKED_UNIFORM, Paint, color_rows
from particle_sim.core.quantize import encode_points, paint_points
from particle_sim.core.system import ParticleSystem
from particle_sim.wire import cloud, segment_frame


def warm_up() -> None:
    """Run each numba kernel of a step once (numba backend only; a no-op without numba)."""
    from particle_sim.core.backend import numba_available

    if not numba_available():
        return
    ps = ParticleSystem(2, backend='numba')
    seg, frame = segment_frame.reuse(None, 2), cloud.reuse(None, 2)
    head, disp = np.zeros((2, 3), np.float32), np.zeros((2, 3), np.int16)  # the scratch pair
    ps.step(out=seg.points)
    ps.step(compact=(head, disp))
    for mode in COLOR_MODES:
        ps.step(compact=(frame.head, frame.disp), paint=Paint(frame.rgb, mode))
        rows = color_rows(mode, use_numba=True, age=ps.age_into(None), life=ps.life, v=ps.v,
                          m=ps.m)
        encode_points(ps.segments, frame.head, frame.disp, frame.rgb, rows, PACKED_LUT,
                      PACKED_UNIFORM)
        paint_points(frame.rgb, rows, PACKED_LUT, PACKED_UNIFORM)


if __name__ == '__main__':  # `make venv` fills numba's cache once, at install time
    warm_up()
