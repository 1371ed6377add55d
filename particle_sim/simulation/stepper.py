"""The simulator's stepper thread: fixed-rate steps on the steady clock, frames to the senders.

Each step takes the latest inputs (:class:`~particle_sim.simulation.inputs.Inputs`) and, for
every particle topic that has subscribers (:mod:`~particle_sim.simulation.outputs`), a reused
CDR frame from that topic's frame pipe: the kernel steps straight into the segments frame, or
into the cloud frame's points when only the cloud takes the step, or into a compact scratch
pair when no frame does; then each frame is coloured,
stamped and submitted; each topic's sender thread publishes it while the next step runs. An
unwatched topic costs nothing per step. The stepper never waits for a sender: a pipe whose
frames are all in flight makes its topic skip that step (transport/frame_pipe.py). A failure
to build, fill or send one topic's frame is logged once, counted and tried again on the next
step (kinds ``<topic> alloc``, ``encode``, ``publish`` of the Failures below); the other
topic and the physics go on. No
ROS imports: the node injects what touches ROS (pipes, subscriber counts, clock, scene
publisher).

Requests from the node's services (:mod:`~particle_sim.simulation.requests`: reset, one step
while paused, burst) wake the thread and are carried out between two steps, each with a frame
of its own; the fixed-rate schedule of the steps is not moved by them. A parameter change
wakes it too (:meth:`Stepper.wake`), and the next step is never further away than one period
of the current ``step_rate``, so a rate set back from 0.1 Hz to 60 Hz steps again within
1/60 s. Below 2 Hz the last frame is also republished twice a second between steps (as while
paused), so a viewer does not call a slow simulation "no data".

A failure on the hot path (a step, a resize, the scene) is logged once, counted in the
diagnostics, and the next step tries again (:class:`~particle_sim.wire.reports.Failures`);
a resize that fails keeps the particles there are.
"""

import threading
import time
from typing import Any, Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from particle_sim.core.backend import use_kernel_threads
from particle_sim.core.colors import Paint, color_rows
from particle_sim.core.system import ParticleSystem
from particle_sim.simulation import stats
from particle_sim.simulation.inputs import Inputs
from particle_sim.simulation.pacing import schedule
from particle_sim.simulation.requests import Request, Requests
from particle_sim.simulation.warmup import warm_up
from particle_sim.wire.markers import encode_marker_array
from particle_sim.wire.reports import Failures
from particle_sim.wire.scene_markers import scene_markers

SPEED_SCALE = 8.0  # [m/s] speed shown at the top of the colour ramp
PAUSED_REPUBLISH = 0.5  # [s] while paused, the last frame goes out this often
STOPPING = 'the simulator is shutting down'


def _mass_range(p: Any) -> Tuple[float, float]:
    """The masses [kg] the colour ramp spans: those of new particles."""
    return p.mass_mean - p.mass_spread, p.mass_mean + p.mass_spread


def _xyz(v: Any) -> str:
    return '(' + ', '.join(f'{float(c):.4g}' for c in v) + ')'


class Stepper:
    """Steps ``system`` at ``inputs.live['step_rate']`` in a thread of its own.

    ``outputs`` are the particle topics (:class:`~particle_sim.simulation.outputs.Output`,
    each with its :class:`~particle_sim.transport.frame_pipe.FramePipe`); a
    :class:`~particle_sim.simulation.outputs.SegmentsOutput` among them receives the step
    itself. ``stamp()`` is the clock's (sec, nanosec); ``publish_scene(bytes)`` sends
    ``scene/markers``; ``log_error(text)`` and ``log_info(text)`` report. ``failures`` counts
    what goes wrong per topic (the node's sender threads report into it too).
    """

    def __init__(self, system: ParticleSystem, inputs: Inputs, outputs: Sequence[Any],
                 stamp: Callable[[], Tuple[int, int]],
                 publish_scene: Callable[[bytes], None],
                 log_error: Callable[[str], None],
                 log_info: Optional[Callable[[str], None]] = None,
                 failures: Optional[Failures] = None) -> None:
        self.system, self.inputs, self.outputs = system, inputs, list(outputs)
        self._segments = next((o for o in self.outputs if o.name.endswith('segments')), None)
        self._cloud = next((o for o in self.outputs if o.name.endswith('cloud')), None)
        self._stamp = stamp
        self._publish_scene, self._log_error = publish_scene, log_error
        # the node's sender threads report their publish outcomes into the same counts
        self.failures = failures or Failures(log_error, log_info or log_error)
        self._scratch: Optional[np.ndarray] = None  # segments when no segments frame is built
        self._scratch_compact: Optional[Tuple[np.ndarray, np.ndarray]] = None  # no frame at all
        self._rows: Optional[np.ndarray] = None  # the step's colour ramp rows, reused
        self._age: Optional[np.ndarray] = None  # the particles' ages for the rows, reused
        self._threads_for = -1  # the particle count the numba thread count was set for
        self.window = stats.Window()
        self.dropped_total = 0
        self.steps_total = 0
        self._last_publish = 0.0
        self._stop = threading.Event()
        self.requests = Requests()
        self._thread = threading.Thread(target=self._run, name='simulator-step', daemon=True)

    def start(self) -> None:
        self._thread.start()

    def wake(self) -> None:
        """A parameter changed: look at the schedule again now (a new rate, paused...)."""
        self.requests.wake.set()

    def note_setpoint(self) -> None:
        """Count one received setpoint message (good or not) in this window."""
        self.window.setpoints += 1

    def report(self) -> stats.Report:
        """The status of the window since the last call; a fresh window starts."""
        w, self.window = self.window, stats.Window()
        now = time.monotonic()
        topics = [stats.TopicReport(o.name, o.count, o.pipe.take_stats(), o.take_fill_ms(),
                                    o.clamped, o.failure_totals(self.failures))
                  for o in self.outputs]
        return stats.report(
            w, now, target=self.inputs.live['step_rate'], topics=topics,
            count=self.system.count, backend=self.system.backend,
            dropped_total=self.dropped_total, steps_total=self.steps_total,
            step=self.system.steps, failures=self.failures.take_window(),
            failures_total=self.failures.total, failing=self.failures.failing(),
            requested=self.inputs.live['particle_count'])

    def _sync(self) -> bool:
        """Apply the latest parameters and setpoints and bring the pool to ``particle_count``;
        returns whether the scene changed.

        A resize that fails (MemoryError) keeps the particles there are and is tried again
        every step until it works or the count is set to what the pool holds.
        """
        taken = self.inputs.take()
        scene = False
        if taken is not None:
            self.system.params, scene = taken
        n = self.inputs.live['particle_count']
        kind = 'resizing the particle pool'
        if n != self.system.count:
            try:
                self.system.resize(n)
            except MemoryError as e:
                self.failures.failed(kind, f'{n} particles: {e!r}; stepping on with '
                                     f'{self.system.count}')
                return scene
        self.failures.ok(kind)  # the pool holds what is asked (again)
        return scene

    def step_once(self, request: Optional[Request] = None, hold: bool = False) -> None:
        """One tick: a scheduled step (or, while paused or ``hold``, a republish of the frozen
        frame when due), or the ``request`` (reset, step, burst) with the frame that shows it."""
        t0 = time.perf_counter()
        scene = self._sync()
        ps, v = self.system, self.inputs.live
        paused = v['paused'] or hold
        if request is None:
            stepping = not paused
            if paused and not scene and t0 - self._last_publish < PAUSED_REPUBLISH:
                return
        elif request.kind == 'step' and not paused:
            request.finish(False, 'refused: ~/step makes one step while paused is true, and '
                           'the simulation is running (set paused to true first)')
            return
        else:
            stepping = request.kind == 'step'
        if ps.backend == 'numba' and self._threads_for != ps.count:
            use_kernel_threads(ps.count)  # one thread for small systems (core/backend.py)
            self._threads_for = ps.count
        stamp = self._stamp()
        frames = self._acquire(ps.count, v)  # only topics with subscribers; never waits
        seg_frame = frames.get(self._segments) if self._segments is not None else None
        cloud_frame = frames.get(self._cloud) if self._cloud is not None else None
        compact, paint = None, None  # where a step writes when only the cloud takes it
        if self._cloud is not None and cloud_frame is not None:
            compact = self._cloud.compact(cloud_frame)
            paint = Paint(cloud_frame.rgb, v['color_mode'], SPEED_SCALE, _mass_range(ps.params))
        tw = time.perf_counter()
        message = ''
        try:
            target = seg_frame.points if seg_frame is not None else None
            if stepping and target is None and compact is not None:
                ps.step(compact=compact, paint=paint)  # straight into the cloud frame
            elif stepping and target is not None:
                ps.step(out=target)  # straight into the segments frame
            elif stepping:  # nobody takes this step: the smallest form, into a scratch pair
                ps.step(compact=self._own_compact(ps.count))
            elif seg_frame is not None or request is not None or cloud_frame is not None:
                # the frozen segments, then any change, go here; the cloud is encoded from them
                ps.use_segments(target if target is not None else self._own(ps.count))
            if request is not None:
                message = self._carry_out(request)
        except BaseException as e:
            for out, frame in frames.items():
                out.pipe.release(frame)  # back to the pool, or the topic would starve
            if request is not None:
                request.finish(False, str(e) if isinstance(e, ValueError) else
                               f'{request.kind} failed: {e!r}')
                if isinstance(e, ValueError):
                    return  # refused with its reason; nothing changed
            raise
        t1 = time.perf_counter()
        self._fill(frames, stamp, v['color_mode'], keep=request is not None)
        t2 = time.perf_counter()
        p = ps.params
        if scene:
            try:
                self._publish_scene(encode_marker_array(scene_markers(
                    p.emitter, p.attractor, p.obstacle_centers, p.obstacle_radii, p.wind,
                    p.capture_radius, v['frame_id'], stamp, p.scene_center)))
            except Exception as e:  # noqa: BLE001 - the step is made; the next change retries
                self.failures.failed('publishing scene/markers', repr(e))
            else:
                self.failures.ok('publishing scene/markers')
        t3 = time.perf_counter()
        self._last_publish = t0
        if request is not None:
            request.finish(True, message)
        if not stepping:
            return
        s = self.window
        s.steps += 1
        s.respawns += ps.respawn_count
        s.wait_ms += 1e3 * (tw - t0)
        s.step_ms += 1e3 * (t1 - tw)
        s.encode_ms += 1e3 * (t2 - t1)
        s.publish_ms += 1e3 * (t3 - t2)
        s.max_ms = max(s.max_ms, 1e3 * (t3 - t0))
        self.steps_total += 1

    def _carry_out(self, request: Request) -> str:
        """Apply a reset or burst to the system (a step is already made); the reply text."""
        ps, a = self.system, request.args
        if request.kind == 'reset':
            ps.reset(a['seed'])
            return (f'{ps.count} particles respawned at the emitter {_xyz(ps.params.emitter)} m '
                    f'from seed {a["seed"]}; step 0')
        if request.kind == 'burst':
            idx = ps.burst(a['count'], a['position'], a['velocity'], a['spread'])
            return (f'the {idx.size} oldest particles respawned at {_xyz(a["position"])} m, '
                    f'velocity {_xyz(a["velocity"])} +- {a["spread"]:g} m/s')
        if request.kind == 'step':
            return f'one step of {ps.params.dt:g} s; now at step {ps.steps}'
        raise ValueError(f'unknown request {request.kind!r}')

    def _own(self, n: int) -> np.ndarray:
        """The stepper's own (n, 2, 3) segments buffer, for steps no segments frame takes."""
        if self._scratch is None or self._scratch.shape[0] != n:
            self._scratch = np.zeros((n, 2, 3))
        return self._scratch

    def _own_compact(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """The stepper's own compact pair (head (n, 3) float32, disp (n, 3) int16), for steps
        no frame takes (18 bytes a particle against 48 for segments)."""
        if self._scratch_compact is None or self._scratch_compact[0].shape[0] != n:
            self._scratch_compact = (np.zeros((n, 3), np.float32), np.zeros((n, 3), np.int16))
        return self._scratch_compact

    def _acquire(self, n: int, live: Dict[str, Any]) -> Dict[Any, Any]:
        """{output: frame} for every topic that has subscribers and a frame to spare."""
        frames = {}
        for out in self.outputs:
            if not out.wanted():
                continue
            try:
                frame = out.pipe.acquire(*out.layout(n, live))
            except Exception as e:  # noqa: BLE001 - MemoryError and the like: this topic only
                self.failures.failed(out.kind('alloc'), repr(e))
                continue
            self.failures.ok(out.kind('alloc'))
            if frame is not None:
                frames[out] = frame
        return frames

    def _fill(self, frames: Dict[Any, Any], stamp: Tuple[int, int], color_mode: str,
              keep: bool) -> None:
        """Colour, stamp and submit each frame (the system holds this step's segments)."""
        if not frames:
            return
        ps = self.system
        rows = None
        try:
            if any(out.needs_rows(frame, ps) for out, frame in frames.items()):
                if color_mode == 'age':
                    self._age = ps.age_into(self._age)
                rows = self._rows = color_rows(
                    color_mode, out=self._rows, use_numba=ps.backend == 'numba',
                    age=self._age if color_mode == 'age' else None, life=ps.life, v=ps.v,
                    m=ps.m, speed_scale=SPEED_SCALE, mass_range=_mass_range(ps.params))
        except Exception as e:  # noqa: BLE001 - counted for every topic waiting for it
            for out, frame in frames.items():
                out.pipe.release(frame)
                self.failures.failed(out.kind('encode'), repr(e))
            return
        for out, frame in frames.items():
            t0 = time.perf_counter()
            try:
                out.fill(frame, ps, rows, stamp)
            except Exception as e:  # noqa: BLE001 - this topic only; tried again next step
                out.pipe.release(frame)
                self.failures.failed(out.kind('encode'), repr(e))
                continue
            out.fill_s += time.perf_counter() - t0
            out.filled += 1
            self.failures.ok(out.kind('encode'))
            out.pipe.submit(frame, keep=keep)

    def _serve(self) -> None:
        """Carry out every queued request now, each with its own frame."""
        for request in self.requests.take_all():
            try:
                self.step_once(request)
            except Exception as e:  # noqa: BLE001 - answered already; report and carry on
                self.failures.failed(f'~/{request.kind}', repr(e))

    def _run(self) -> None:
        """Fixed-rate loop on the steady clock, with bounded catch-up (see pacing.py)."""
        if self.system.backend == 'numba':
            try:
                warm_up()  # every kernel compiled before a subscriber waits for one
            except Exception as e:  # noqa: BLE001 - the steps compile what they need anyway
                self.failures.failed('compiling the kernels', repr(e))
        next_t = time.monotonic()
        wake = self.requests.wake
        while not self._stop.is_set():
            self._serve()  # requests first: their callers are waiting
            period = 1.0 / self.inputs.live['step_rate']
            now = time.monotonic()
            next_t = min(next_t, now + period)  # a faster new rate never waits out the old one
            if now < next_t:
                wait = next_t - now
                if period > PAUSED_REPUBLISH:  # slow: the frozen frame again, as while paused
                    due = self._last_publish + PAUSED_REPUBLISH - time.perf_counter()
                    if due <= 0:
                        self._tick(hold=True)
                        continue
                    wait = min(wait, due)
                wake.wait(wait)  # a request, a parameter set or stop wakes it at once
                wake.clear()  # before the next _serve, so no request is missed
                continue
            skip, next_t = schedule(now, next_t, period)
            if skip:
                self.window.dropped += skip
                self.dropped_total += skip
            self._tick()
            if self.steps_total == 1:  # the first step may include JIT loading: not a drop
                next_t = time.monotonic() + period

    def _tick(self, hold: bool = False) -> None:
        """One scheduled step (or held republish); a failure is reported once and the next
        tick tries again."""
        try:
            self.step_once(hold=hold)
        except Exception as e:  # noqa: BLE001 - keep stepping; report and carry on
            self.failures.failed('step', repr(e))
        else:
            self.failures.ok('step')

    def stop(self) -> None:
        """Stop the thread (idempotent); the pipe is its owner's to stop. Queued requests
        and later ones are refused."""
        self._stop.set()
        self.requests.close(STOPPING)
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
