"""Every process-wide setting a node makes, in one call: :func:`tune_process`, before rclpy.

- the Fast DDS profile of the node's role, through the environment, unless the user set one
  (:mod:`~particle_sim.transport.dds`);
- glibc malloc thresholds that keep frame buffers on the heap
  (:mod:`~particle_sim.transport.malloc_tuning`);
- where asked (the simulator), a short GIL switch interval, so the stepper thread gets the GIL
  back quickly from a busy executor thread;
- OpenMP threads that sleep, not spin, between numba's parallel regions
  (``OMP_WAIT_POLICY=PASSIVE``, unless the user set it): GNU OpenMP's default spin made a 1 ms
  colour pass at 1M particles take 8 ms of wall and CPU time with the second core busy (the
  spinning thread kept its sibling off the core), 1.2 ms once passive.

:func:`~particle_sim.ros.node_main.run` calls it first and, once the node is built, freezes
the start-up objects (:func:`freeze_startup_objects`). No ROS imports.
"""

import gc
import os
import sys
from dataclasses import dataclass
from typing import Optional

from particle_sim.transport.dds import PROFILE_ENV_VARS, apply_fastdds_profile
from particle_sim.transport.malloc_tuning import MMAP_THRESHOLD, TRIM_THRESHOLD, keep_frame_buffers

# The simulator's GIL hand-over interval [s] (Python's default is 5 ms, paid at every numpy or
# DDS call that releases the GIL while the executor thread is busy).
SWITCH_INTERVAL = float(os.environ.get('PARTICLE_SIM_SWITCH_INTERVAL', '0.0005'))


@dataclass(frozen=True)
class Tuning:
    """What :func:`tune_process` did, for the node's start-up log line."""

    profile: str  # the Fast DDS profile in effect, and who chose it
    malloc: str  # the malloc thresholds, or why there are none
    switch_interval: float  # [s] the interpreter's switch interval afterwards
    omp_wait: str = ''  # OMP_WAIT_POLICY in effect

    def describe(self) -> str:
        """One line: profile, malloc thresholds, switch interval and the gc freeze."""
        return (f'process tuning: Fast DDS profile {self.profile}; malloc {self.malloc}; '
                f'GIL switch interval {1e3 * self.switch_interval:g} ms; '
                f'OMP_WAIT_POLICY {self.omp_wait}; gc.freeze() after start-up')


def _profile(role: str, path: Optional[str]) -> str:
    if path is not None:
        return f'{path} (role {role})'
    for name in PROFILE_ENV_VARS:
        if os.environ.get(name):
            return f"user's {name}={os.environ[name]}"
    return 'none (the shipped profile was not found)'


def tune_process(role: str = 'large', switch_interval: Optional[float] = None) -> Tuning:
    """Apply every process-wide setting; ``role`` picks the Fast DDS profile (dds.PROFILES).

    ``switch_interval`` [s] replaces Python's GIL switch interval when given.
    """
    profile = _profile(role, apply_fastdds_profile(role=role))
    if keep_frame_buffers():
        malloc = f'thresholds mmap {MMAP_THRESHOLD >> 20} MB, trim {TRIM_THRESHOLD >> 20} MB'
    elif os.environ.get('PARTICLE_SIM_MALLOC_TUNING', '1') == '0':
        malloc = 'defaults (PARTICLE_SIM_MALLOC_TUNING=0)'
    else:
        malloc = 'defaults (the C library took no thresholds)'
    if switch_interval is not None:
        sys.setswitchinterval(switch_interval)
    # read by libgomp when numba first loads its OpenMP layer, after this
    omp_wait = os.environ.setdefault('OMP_WAIT_POLICY', 'PASSIVE')
    return Tuning(profile, malloc, sys.getswitchinterval(), omp_wait)


def freeze_startup_objects() -> None:
    """Move everything allocated so far out of the garbage collector's sight.

    Start-up objects (modules, numba, rclpy: ~100k) live for good; frozen, a full collection
    scans only what came later (28 ms -> well under 1 ms) instead of stalling a 60 Hz frame.
    """
    gc.freeze()
