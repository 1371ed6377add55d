"""The one place that decides between the numpy reference and the fused numba kernel."""

import os
from typing import Callable, Optional

import numpy as np

from particle_sim.core.limits import BACKENDS
from particle_sim.core.sim_params import SimParams

# kernel(segments (N, 2, 3), x (3, N), v (3, N), m (N,), life (N,), respawn flags (N,), params)
Kernel = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                   SimParams], None]
# compact(head (N, 3) float32, disp (N, 3) int16, 1 / quantum, largest |disp|, x, v, m, life,
# respawn flags, params[, paint args]) -> how many displacements were scaled down
# (core/quantize.py's form; the paint args come from core/colors.Paint.kernel_args)
CompactKernel = Callable[..., int]


def numba_available() -> bool:
    """True when the optional numba kernel can be imported."""
    try:
        from particle_sim.core import kernel_numba  # noqa: F401
    except ImportError:
        return False
    return True


def resolve(backend: str) -> str:
    """``numpy`` or ``numba`` for a requested ``auto``, ``numpy`` or ``numba``.

    ``auto`` picks numba when it is installed; asking for numba without it is a ValueError.
    """
    if backend not in BACKENDS:
        raise ValueError(f'unknown backend {backend!r}; use one of {", ".join(BACKENDS)}')
    if backend == 'auto':
        return 'numba' if numba_available() else 'numpy'
    if backend == 'numba' and not numba_available():
        raise ValueError('backend numba requested but numba is not installed')
    return backend


def numba_kernel() -> Kernel:
    """The fused kernel's step (imports numba on first use)."""
    from particle_sim.core.kernel_numba import step_kernel

    return step_kernel


def numba_compact_kernel() -> CompactKernel:
    """The fused kernel's step that writes the compact segments (imports numba on first use)."""
    from particle_sim.core.kernel_numba import step_kernel_compact

    return step_kernel_compact


# Below this many particles the numba kernels of a step run on one thread. On a machine whose
# other core is busy (the simulator's own sender thread, a reader, other tenants) a parallel
# region waits for its second thread to get a core: the cloud encode at 100k took a median
# 6.9 ms on two threads against 0.8 ms on one, with one core kept busy.
PARALLEL_FROM = 400_000
# Cores left to the topics' sender threads and to readers on the same machine, from
# PARALLEL_FROM particles on. At 1M particles on 2 cores, with a cloud reader in another
# process: 29-30 Hz with the kernel on one thread, 26-28 Hz on two (the second thread took the
# core the sender and the reader needed, and two threads streaming memory cost 35 ms of CPU a
# step against 28 on one).
SPARE_CORES = 1


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def kernel_threads(n: int, cores: Optional[int] = None) -> int:
    """How many threads the numba kernels should use for ``n`` particles on ``cores`` cores
    (default: :func:`usable_cores`): one below :data:`PARALLEL_FROM`, else all but
    :data:`SPARE_CORES`, at least one and at most numba's configured count."""
    import numba

    if n < PARALLEL_FROM:
        return 1
    configured: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    spare = (cores if cores is not None else usable_cores()) - SPARE_CORES
    return max(1, min(configured, spare))


def use_kernel_threads(n: int) -> None:
    """Set the calling thread's numba thread count for steps of ``n`` particles (numba's count
    is per calling thread, so other threads keep theirs)."""
    import numba

    numba.set_num_threads(kernel_threads(n))
