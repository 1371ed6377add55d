"""The particle system: state as arrays, stepped by either backend, respawned at the emitter.

State (N particles), following Witkin's particle-dynamics notes:

- ``x`` (N, 3) float64 positions [m]
- ``v`` (N, 3) float64 velocities [m/s]
- ``m`` (N,) float64 masses [kg]
- ``life`` (N,) int32 steps left before respawn; ``age`` (N,) int64 steps since spawn

One :meth:`ParticleSystem.step` does, in order:

1. integrate with explicit Euler (:mod:`~particle_sim.core.integrate`), ``s <- s + dt *
   deriv(s)``, where ``deriv(s) = (v, f / m)`` sums the forces of :mod:`~particle_sim.core.forces`
   (``f = k1 m d / r^2 - k2 (v - v_wind)``); both ``x`` and ``v`` come from the old state;
2. collide with every sphere (:mod:`~particle_sim.core.collide`);
3. respawn at the emitter when the lifetime reaches 0, when farther than ``far_distance`` from
   ``scene_center``, or when closer than ``capture_radius`` to the attractor.

Besides stepping: :meth:`ParticleSystem.reset` starts again from the emitter with a re-seeded
generator, and :meth:`ParticleSystem.burst` respawns the oldest particles at a given point
(both checked by :mod:`~particle_sim.core.burst`'s rules where they take arguments).

Drag never removes more than the whole relative velocity in one step (``k2 dt / m <= 1``, the
stability limit of explicit Euler); the other limits are in :mod:`~particle_sim.core.limits`.
"""

from typing import Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

from particle_sim.core import backend as backends
from particle_sim.core.burst import burst_problem
from particle_sim.core.collide import collide_continuous, collide_discrete, squared_distances
from particle_sim.core.colors import Paint
from particle_sim.core.forces import make_deriv
from particle_sim.core.integrate import euler_step
from particle_sim.core.limits import MAX_SPEED, MIN_MASS_FRACTION
from particle_sim.core.quantize import DISP_MAX, INV_QUANTUM, QUANTUM, quantize
from particle_sim.core.sim_params import SimParams

Compact = Tuple[np.ndarray, np.ndarray]  # head (N, 3) float32 [m], disp (N, 3) int16 [quanta]


class ParticleSystem:
    """N particles, stepped by the numpy reference or the fused numba kernel.

    ``segments`` (N, 2, 3) float64 holds each particle's position before ``[:, 0]`` and after
    ``[:, 1]`` the last step, in LINE_LIST order; a particle respawned in the step has both ends
    at its new position. Positions and velocities are stored component-major, (3, N), which
    keeps numpy on contiguous rows and lets numba load them as plain streams; ``x`` and ``v``
    are (N, 3) views of that storage.

    A step can instead write its segments in the compact form of :mod:`~particle_sim.core.quantize`
    (float32 heads, int16 mm displacements) straight into a cloud frame: ``step(compact=(head,
    disp))``. ``compact`` then holds that pair, and with the numba backend ``segments`` is not
    written (the point: 48 bytes less written and read per particle). Until the next full step,
    :meth:`use_segments` rebuilds the segments from the pair, the ends exact, the starts within
    the quantization's 0.5 mm per axis.
    """

    def __init__(self, count: int, params: Optional[SimParams] = None, seed: int = 0,
                 backend: str = 'auto') -> None:
        self.params = params if params is not None else SimParams()
        self.rng = np.random.default_rng(seed)
        self.respawn_count = 0
        self.steps = 0
        self.backend = ''
        self._kernel: Optional[backends.Kernel] = None
        self._compact_kernel: Optional[backends.CompactKernel] = None
        self.compact: Optional[Compact] = None  # what the last step wrote, if compact
        self.clamped = 0  # displacements the last compact step scaled down to fit
        self._stale = False  # segments older than ``compact`` (a compact numba step)
        self.painted: Optional[Paint] = None  # the colours the last compact step wrote
        self._own: Optional[np.ndarray] = None  # see _own_segments
        self._alloc(0)
        self.set_backend(backend)
        self.resize(count)

    def set_backend(self, backend: str) -> None:
        """Select ``auto``, ``numpy`` or ``numba``; the state carries over unchanged."""
        self.backend = backends.resolve(backend)
        numba = self.backend == 'numba'
        self._kernel = backends.numba_kernel() if numba else None
        self._compact_kernel = backends.numba_compact_kernel() if numba else None

    @property
    def count(self) -> int:
        return int(self.m.shape[0])

    @property
    def x(self) -> np.ndarray:
        """Positions (N, 3) [m], a view."""
        return self._x.T

    @property
    def v(self) -> np.ndarray:
        """Velocities (N, 3) [m/s], a view."""
        return self._v.T

    @property
    def age(self) -> np.ndarray:
        """Steps since each particle spawned, (N,) int64 (a new array)."""
        return self.steps - self.born

    def age_into(self, out: Optional[np.ndarray]) -> np.ndarray:
        """:attr:`age` written into ``out`` (N,) int64 when it fits, else into a new array
        (returned): the simulator reuses one buffer instead of 8 MB a step at 1M."""
        if out is None or out.shape != self.born.shape or out.dtype != self.born.dtype:
            out = np.empty_like(self.born)
        return np.subtract(self.steps, self.born, out=out)

    def _alloc(self, n: int) -> None:
        self.segments = np.zeros((n, 2, 3))
        self._x = np.zeros((3, n))
        self._v = np.zeros((3, n))
        self.m = np.ones(n)
        self.life = np.ones(n, dtype=np.int32)
        self.born = np.zeros(n, dtype=np.int64)
        self.respawned = np.zeros(n, dtype=bool)

    def _arrays(self) -> Tuple[np.ndarray, ...]:
        return (self.segments, self._x.T, self._v.T, self.m, self.life, self.born,
                self.respawned)

    def resize(self, n: int) -> None:
        """Grow (new particles are randomized like the first frame) or shrink to the first n."""
        old = self.count
        if n == old:
            return
        keep = min(n, old)
        before = self._arrays()
        compact, stale = self.compact, self._stale
        self._forget_compact()  # the pair has the old size
        self._alloc(n)
        for new, prev in zip(self._arrays(), before):
            new[:keep] = prev[:keep]
        if stale and compact is not None:
            self._rebuild(self.segments[:keep], compact[0][:keep], compact[1][:keep],
                          self._x[:, :keep])
        if n > old:
            self._initialize(np.arange(old, n))

    def _draw(self, k: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Random ejection velocity (k, 3), mass (k,) and lifetime (k,) for new particles."""
        p = self.params
        v = p.ejection_velocity + p.ejection_spread * self.rng.standard_normal((k, 3))
        m = self.rng.uniform(p.mass_mean - p.mass_spread, p.mass_mean + p.mass_spread, k)
        m = np.maximum(m, MIN_MASS_FRACTION * p.mass_mean)
        life = self.rng.integers(p.lifetime_min, p.lifetime_max + 1, k).astype(np.int32)
        return v, m, life

    def _place(self, idx: np.ndarray, x: np.ndarray, v: np.ndarray, m: np.ndarray,
               life: np.ndarray, age: Union[np.ndarray, int]) -> None:
        self._x[:, idx] = x.T
        if not self._stale:  # (stale: they are rebuilt from compact; the buffer may be in use)
            self.segments[idx, 0] = x
            self.segments[idx, 1] = x
        if self.compact is not None:  # the same bytes the cloud encode gives a still segment
            head, disp, clamped = quantize(np.stack([x, x], axis=1))
            self.compact[0][idx] = head
            self.compact[1][idx] = disp
            self.clamped += clamped
        if self.painted is not None:  # their new colours
            self.painted.rgb[idx] = self.painted.packed(
                np.broadcast_to(age, idx.shape), life, v, m)
        self._v[:, idx] = v.T
        self.m[idx] = m
        self.life[idx] = life
        self.born[idx] = self.steps - age

    def _initialize(self, idx: np.ndarray) -> None:
        """A full scene from the first frame: random positions between emitter and attractor,
        random velocities and masses, and ages spread over the lifetime so respawns stagger."""
        p = self.params
        k = idx.size
        v, m, life = self._draw(k)
        mid = 0.5 * (p.emitter + p.attractor)
        radius = 0.5 * np.linalg.norm(p.attractor - p.emitter) + 0.5
        u = self.rng.standard_normal((k, 3))
        u /= np.maximum(np.linalg.norm(u, axis=1), 1e-12)[:, None]
        x = mid + u * (radius * np.cbrt(self.rng.random(k)))[:, None]
        age = (self.rng.random(k) * life).astype(np.int32)
        self._place(idx, x, v, m, life - age, age)

    def set_state(self, x: Optional[ArrayLike] = None, v: Optional[ArrayLike] = None,
                  m: Optional[ArrayLike] = None, life: Optional[ArrayLike] = None) -> None:
        """Overwrite positions (N, 3) [m], velocities (N, 3) [m/s], masses (N,) [kg] or
        lifetimes (N,) [steps]; both segment ends are set to the new positions."""
        if x is not None:
            xs = np.broadcast_to(np.asarray(x, dtype=np.float64), (self.count, 3))
            self._x[:] = xs.T
            self.segments[:, 0] = xs
            self.segments[:, 1] = xs
            self._forget_compact()  # the segments are whole again
        if v is not None:
            self._v[:] = np.broadcast_to(np.asarray(v, dtype=np.float64), (self.count, 3)).T
        if m is not None:
            self.m[:] = m
        if life is not None:
            self.life[:] = life

    def respawn(self, idx: np.ndarray) -> None:
        """Reset particles idx (K,) at the emitter with fresh velocity, mass and lifetime."""
        k = idx.size
        self.respawn_count = int(k)
        if k:
            v, m, life = self._draw(k)
            x = np.broadcast_to(self.params.emitter, (k, 3))
            self._place(idx, x, v, m, life, 0)

    def step(self, out: Optional[np.ndarray] = None, compact: Optional[Compact] = None,
             paint: Optional[Paint] = None) -> None:
        """Advance one step of ``params.dt``: integrate, collide, respawn.

        ``out`` (N, 2, 3) float64, C-contiguous, becomes ``segments`` and receives this step's
        segments. Every element is rewritten each step, so it can be any buffer, such as the
        message about to be published. ``compact`` (head (N, 3) float32, disp (N, 3) int16,
        views of any strides, such as a cloud frame's fields) receives them in the compact form
        instead (see the class docstring); ``clamped`` counts the displacements scaled down.
        With ``compact``, ``paint`` also writes the packed colour of each particle's new state
        into ``paint.rgb`` (then ``painted``), in the same pass with the numba backend.
        """
        if out is None and compact is not None and self._compact_kernel is None:
            out = self._own_segments()  # numpy steps into segments, then encodes them
        if out is not None:
            self._check_out(out)
            self.segments = out
        self._forget_compact()
        self.clamped = 0
        if compact is not None and self._compact_kernel is not None:
            # counts the displacements of the particles that stay (respawns are placed below)
            args = () if paint is None else (paint.kernel_args(self.born, self.steps + 1),)
            self.clamped = self._compact_kernel(
                compact[0], compact[1], INV_QUANTUM, float(DISP_MAX), self._x, self._v,
                self.m, self.life, self.respawned, self.params, *args)
            self.compact, self._stale, self.painted = compact, True, paint
        elif self._kernel is not None:
            self._kernel(self.segments, self._x, self._v, self.m, self.life, self.respawned,
                         self.params)
        else:
            self._step_numpy()
        self.steps += 1
        self.respawn(np.flatnonzero(self.respawned))
        if compact is not None and not self._stale:  # numpy: encoded from the segments
            self.clamped = quantize(self.segments, compact[0], compact[1])[2]
            self.compact = compact
            if paint is not None:
                paint.rgb[...] = paint.packed(self.age, self.life, self.v, self.m)
                self.painted = paint

    def _own_segments(self) -> np.ndarray:
        """The system's own (N, 2, 3) buffer, for numpy steps that only a compact pair takes
        (``segments`` may be a frame still being sent)."""
        own = self._own
        if own is None or own.shape != self.segments.shape:
            own = self._own = np.zeros(self.segments.shape)
        return own

    def _check_out(self, out: np.ndarray) -> None:
        if (out.shape != self.segments.shape or out.dtype != np.float64
                or not out.flags.c_contiguous or not out.flags.writeable):
            raise ValueError(f'out must be a writable C-contiguous float64 array of shape '
                             f'{self.segments.shape}, got {out.dtype} {out.shape}')

    @staticmethod
    def _rebuild(out: np.ndarray, head: np.ndarray, disp: np.ndarray, x: np.ndarray) -> None:
        """Segments (K, 2, 3) from the compact pair: ends from the positions x (3, K), starts
        ``head - QUANTUM * disp`` in float64."""
        out[:, 1] = x.T
        np.multiply(disp, -QUANTUM, out=out[:, 0])
        out[:, 0] += head

    def use_segments(self, out: np.ndarray) -> None:
        """Make ``out`` (N, 2, 3) float64 the segments buffer, with the current segments copied
        into it (rebuilt from ``compact`` after a compact step), so what changes them next
        (:meth:`reset`, :meth:`burst`) writes there and not into a buffer that may still be in
        use elsewhere (a frame being sent)."""
        self._check_out(out)
        if self._stale and self.compact is not None:
            self._rebuild(out, self.compact[0], self.compact[1], self._x)
            self.segments = out
        elif out is not self.segments:
            np.copyto(out, self.segments)
            self.segments = out
        self._forget_compact()

    def _forget_compact(self) -> None:
        """From now on ``segments`` alone holds the last step (no compact pair, no colours)."""
        self.compact, self._stale, self.painted = None, False, None

    def reset(self, seed: int) -> None:
        """Start again: every particle respawns at the emitter, from a generator seeded anew.

        The step counter returns to 0 and ``respawned`` is all true (every segment is
        zero-length at the emitter), so the same ``seed`` and ``params`` always give the same
        state. Velocities and masses are drawn as at any respawn; each first lifetime is a
        fresh lifetime L cut to a uniform share of itself, ``ceil(u L)`` steps with u in (0, 1]
        (like the ages of the first frame), so the first respawns are spread evenly over the
        first ``lifetime_max`` steps instead of all coming at once (all on one step when
        ``lifetime_min == lifetime_max``); from their first respawn on, particles draw whole
        lifetimes.
        """
        self.rng = np.random.default_rng(seed)
        self.steps = 0
        n = self.count
        v, m, life = self._draw(n)
        first = life - (self.rng.random(n) * life).astype(np.int32)  # in [1, life]
        self._place(np.arange(n), np.broadcast_to(self.params.emitter, (n, 3)), v, m, first, 0)
        self.respawned[:] = True
        self.respawn_count = n

    def oldest(self, k: int) -> np.ndarray:
        """Indices (k,) of the k particles that spawned longest ago (ties in any order)."""
        if k >= self.count:
            return np.arange(self.count)
        if k <= 0:
            return np.zeros(0, dtype=np.intp)
        return np.sort(np.argpartition(self.born, k - 1)[:k])  # O(N), not a full sort

    def burst(self, k: int, position: ArrayLike, velocity: ArrayLike,
              spread: float) -> np.ndarray:
        """Respawn the k oldest particles at ``position`` (3,) [m] with velocities ``velocity``
        (3,) [m/s] plus a normal spread of standard deviation ``spread`` [m/s] per axis; mass
        and lifetime are drawn as at any respawn. Their segments become zero-length at the
        point and their age 0. Returns their indices (k,); ValueError (with the reason) when
        :func:`~particle_sim.core.burst.burst_problem` refuses the request.
        """
        reason = burst_problem(k, position, velocity, spread, self.count, self.params)
        if reason:
            raise ValueError(reason)
        idx = self.oldest(k)
        _, m, life = self._draw(idx.size)
        v = np.asarray(velocity, dtype=np.float64) + spread * self.rng.standard_normal(
            (idx.size, 3))
        x = np.broadcast_to(np.asarray(position, dtype=np.float64), (idx.size, 3))
        self._place(idx, x, v, m, life, 0)
        return idx

    def _step_numpy(self) -> None:
        p = self.params
        x0 = self._x
        x, v = euler_step(make_deriv(self.m, p), (x0, self._v), p.dt)
        np.clip(v, -MAX_SPEED, MAX_SPEED, out=v)
        if p.collision_detection == 'continuous':
            collide_continuous(x0, x, v, p)
        else:
            collide_discrete(x, v, p)
        self.segments[:, 0] = x0.T
        self.segments[:, 1] = x.T
        self._x, self._v = x, v
        self.life -= 1
        np.greater(squared_distances(x, p.scene_center), p.far_distance ** 2, out=self.respawned)
        self.respawned |= squared_distances(x, p.attractor) < p.capture_radius ** 2
        self.respawned |= self.life <= 0
