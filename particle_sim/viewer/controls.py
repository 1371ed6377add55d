"""The viewer's control layer: every panel change is a parameter set on another node.

No GL: the panel and the keyboard call these methods, and tests drive them without a window.
:class:`RemoteParams` mirrors some parameters of one remote node: it reads them once through
the standard ``get_parameters`` service, follows ``/parameter_events`` afterwards (so a
``ros2 param set`` made elsewhere moves the sliders), and sends changes through
``set_parameters``, one parameter per request as ``ros2 param set`` does. A rejected value
keeps its ``reason``.

Sets are coalesced per parameter: while one request is in flight, newer values replace each
other and only the last is sent, so a dragged slider never queues up requests. Methods are
safe to call from the render thread; responses arrive on the ROS executor thread.

:class:`RemoteTrigger` calls one ``std_srvs/srv/Trigger`` service of another node (the
simulator's ``reset``, ``step``, ``burst``, the animator's ``reset``) as ``ros2 service call``
does: asynchronously, one call at a time, the answer's ``message`` kept in its status.
"""

import threading
import time
from dataclasses import dataclass

import numpy as np
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from particle_sim.core.sim_params import SPHERE, flat_spheres, spheres
from particle_sim.transport import qos

SIMULATOR_PARAMS = ('dt', 'restitution', 'wind', 'k1', 'k2', 'particle_count', 'color_mode',
                    'obstacles', 'paused')
ANIMATOR_PARAMS = ('t_increment', 'paused', 'show_constraints')
OBSTACLES = 'obstacles'  # status key of the obstacle edits: one set of the one parameter
TIMEOUT = 3.0  # [s] before an unanswered request is reported as lost


@dataclass
class Status:
    """Outcome of the last set of one parameter; ``ok`` is None while it is in flight."""

    ok: object
    reason: str
    when: float


def full_node_name(namespace, name):
    """'/ns/name' for a relative ``name`` seen from ``namespace``; absolute names stay."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def _plain(value):
    """Parameter values as plain Python (tuples/arrays become lists)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        return [v.item() if hasattr(v, 'item') else v for v in value]
    return value


class RemoteParams:
    """The parameters ``names`` of the node ``remote`` (relative names follow our namespace)."""

    def __init__(self, node, remote, names, clock=time.monotonic):
        self.node, self.names, self.clock = node, tuple(names), clock
        self.remote = full_node_name(node.get_namespace(), remote)
        self.client = AsyncParameterClient(node, self.remote)
        self.values = {}        # name -> current value on the remote node
        self.missing = set()    # names the remote node does not declare
        self.status = {}        # name (or OBSTACLES) -> Status
        self._lock = threading.RLock()
        self._inflight = {}     # key -> (send time, {name: value})
        self._pending = {}      # key -> {name: value}, the newest value waiting to be sent
        self._fetch = None      # the get_parameters future, once sent
        self._fetch_sent = 0.0

    # --- reading ----------------------------------------------------------------------------
    @property
    def connected(self):
        return bool(self.values)

    def get(self, name, default=None):
        """The value to show: a value waiting or in flight, else the remote's current value."""
        with self._lock:
            tables = (self._pending.values(), (v for _, v in self._inflight.values()))
            for table in tables:
                for vals in table:
                    if name in vals:
                        return vals[name]
            return self.values.get(name, default)

    def on_event(self, event):
        """A ``ParameterEvent``: take the new values when it is about our remote node."""
        if event.node != self.remote:
            return
        with self._lock:
            for p in list(event.new_parameters) + list(event.changed_parameters):
                if p.name in self.names:
                    self.values[p.name] = _plain(parameter_value_to_python(p.value))
                    self.missing.discard(p.name)
            for p in event.deleted_parameters:
                self.values.pop(p.name, None)

    # --- writing ----------------------------------------------------------------------------
    def set(self, name, value):
        """Ask the remote node to set ``name``; the outcome lands in ``status[name]``."""
        self._submit(name, {name: value})

    def _submit(self, key, values):
        values = {n: self._typed(n, v) for n, v in values.items()}
        with self._lock:
            if key in self._inflight:
                self._pending[key] = values  # newest wins; sent when the answer comes
                return
            self._send(key, values)

    def _typed(self, name, value):
        """Match the remote's type: an int slider on a double parameter sends a double."""
        current = self.values.get(name)
        value = _plain(value)
        if isinstance(current, float) and isinstance(value, (int, np.integer)) \
                and not isinstance(value, bool):
            return float(value)
        if isinstance(current, list) and all(isinstance(v, float) for v in current) \
                and isinstance(value, list):
            return [float(v) for v in value]
        return value

    def _send(self, key, values):
        if not self.client.services_are_ready():
            self.status[key] = Status(False, f'{self.remote} is not available', self.clock())
            return
        params = [Parameter(n, value=v) for n, v in values.items()]
        self._inflight[key] = (self.clock(), values)
        self.status[key] = Status(None, 'sending', self.clock())
        fut = self.client.set_parameters(params)
        fut.add_done_callback(lambda f, k=key, v=values: self._done(k, v, f))

    def _done(self, key, values, future):
        with self._lock:
            entry = self._inflight.get(key)
            if entry is None or entry[1] is not values:
                return  # timed out and replaced
            del self._inflight[key]
            try:
                response = future.result()
                results = getattr(response, 'results', None)
                result = results[0] if results is not None else response.result
                ok, reason = bool(result.successful), result.reason
            except Exception as e:  # noqa: BLE001 - a failed call is a reason to show
                ok, reason = False, f'set failed: {e}'
            if ok:
                self.values.update(values)  # the parameter event will confirm it
                reason = 'ok'
            elif not reason:
                reason = 'rejected (no reason given)'
            self.status[key] = Status(ok, reason, self.clock())
            nxt = self._pending.pop(key, None)
            if nxt is not None:
                self._send(key, nxt)

    # --- housekeeping (ROS thread, a few times a second) -------------------------------------
    def poll(self):
        """Fetch the values once the services are up; report requests that got no answer."""
        now = self.clock()
        with self._lock:
            for key, (sent, _) in list(self._inflight.items()):
                if now - sent > TIMEOUT:
                    del self._inflight[key]
                    self.status[key] = Status(False, f'no answer from {self.remote}', now)
                    nxt = self._pending.pop(key, None)
                    if nxt is not None:
                        self._send(key, nxt)
        if self.values or not self.client.services_are_ready():
            return
        if self._fetch is None or self._fetch.done() or now - self._fetch_sent > TIMEOUT:
            # list first: get_parameters answers nothing at all if one name is undeclared
            self._fetch_sent = now
            self._fetch = self.client.list_parameters(None, None, self._listed)

    def _listed(self, future):
        try:
            listed = set(future.result().result.names)
        except Exception:  # noqa: BLE001 - retried on the next poll
            return
        present = [n for n in self.names if n in listed]
        with self._lock:
            self.missing = set(self.names) - listed
        if present:
            self._fetch_sent = self.clock()
            self._fetch = self.client.get_parameters(present, lambda f: self._fetched(present, f))

    def _fetched(self, names, future):
        try:
            response = future.result()
        except Exception:  # noqa: BLE001 - retried on the next poll
            return
        with self._lock:
            for name, pv in zip(names, response.values):
                value = parameter_value_to_python(pv)
                if value is not None:
                    self.values.setdefault(name, _plain(value))


class RemoteTrigger:
    """The ``std_srvs/srv/Trigger`` service ``name`` (a full name, e.g. /simulator/step).

    :meth:`call` sends a request unless one is in flight and returns at once; ``status`` is
    None before the first call, then a :class:`Status` whose ``ok`` is None while waiting and
    whose ``reason`` is the service's ``message`` (or why there was no answer).
    """

    def __init__(self, node, name, clock=time.monotonic):
        self.name, self.clock = name, clock
        self.client = node.create_client(Trigger, name)
        self.status = None
        self._lock = threading.Lock()
        self._future = None
        self._sent = 0.0

    @property
    def busy(self):
        return self._future is not None

    def call(self):
        """Ask the service; False when it is not available or a call is still in flight."""
        with self._lock:
            if self._future is not None:
                return False
            if not self.client.service_is_ready():
                self.status = Status(False, f'{self.name} is not available', self.clock())
                return False
            self._sent = self.clock()
            self.status = Status(None, 'calling', self._sent)
            future = self._future = self.client.call_async(Trigger.Request())
        future.add_done_callback(self._done)
        return True

    def _done(self, future):
        try:
            response = future.result()
            ok, reason = bool(response.success), response.message
        except Exception as e:  # noqa: BLE001 - a failed call is a reason to show
            ok, reason = False, f'call failed: {e}'
        with self._lock:
            if self._future is not future:
                return  # timed out meanwhile
            self._future = None
            self.status = Status(ok, reason or ('done' if ok else 'refused (no message)'),
                                 self.clock())

    def poll(self):
        """Give up on a call that got no answer within TIMEOUT."""
        with self._lock:
            if self._future is not None and self.clock() - self._sent > TIMEOUT:
                self.client.remove_pending_request(self._future)
                self._future = None
                self.status = Status(False, f'no answer from {self.name} within {TIMEOUT:g} s',
                                     self.clock())


class Controls:
    """What the panel and the keys can do to the simulator and the curve animator."""

    OBSTACLES = OBSTACLES  # for the panel, which imports no ROS

    def __init__(self, node, simulator='simulator', animator='curve_animator'):
        self.sim = RemoteParams(node, simulator, SIMULATOR_PARAMS)
        self.anim = RemoteParams(node, animator, ANIMATOR_PARAMS)
        # simulator services: reset, step, burst; the animator's reset
        self.services = {name: RemoteTrigger(node, f'{self.sim.remote}/{name}')
                         for name in ('reset', 'step', 'burst')}
        self.services['curve_reset'] = RemoteTrigger(node, f'{self.anim.remote}/reset')
        self._sub = node.create_subscription(ParameterEvent, '/parameter_events', self._event,
                                             qos.PARAMETER_EVENTS)
        self._timer = node.create_timer(0.2, self.poll)

    def _event(self, event):
        self.sim.on_event(event)
        self.anim.on_event(event)

    def poll(self):
        self.sim.poll()
        self.anim.poll()
        for trigger in self.services.values():
            trigger.poll()

    # --- services ---------------------------------------------------------------------------
    @property
    def can_step(self):
        """``~/step`` only works while the simulator is paused."""
        return bool(self.sim.get('paused', False))

    def reset(self):
        """All particles back to the emitter (the simulator's ``~/reset``)."""
        return self.services['reset'].call()

    def step(self):
        """One step while paused (``~/step``); the simulator refuses it while running."""
        return self.services['step'].call()

    def burst(self):
        """A burst with the simulator's current ``burst_*`` parameters (``~/burst``)."""
        return self.services['burst'].call()

    def reset_curve(self):
        """The curve animator back to t = 0 (its ``~/reset``)."""
        return self.services['curve_reset'].call()

    # --- simulator --------------------------------------------------------------------------
    def toggle_pause(self):
        """Pause or resume the simulator (its ``paused`` parameter)."""
        if 'paused' in self.sim.missing:
            self.sim.status['paused'] = Status(False, f'{self.sim.remote} has no paused '
                                               'parameter', self.sim.clock())
            return
        self.sim.set('paused', not bool(self.sim.get('paused', False)))

    def set_wind_component(self, axis, value):
        wind = list(self.sim.get('wind', [0.0, 0.0, 0.0]))
        wind[axis] = float(value)
        self.sim.set('wind', wind)

    def obstacles(self):
        """(centres (M, 3), radii (M,)) as the panel should show them [m]."""
        flat = list(self.sim.get('obstacles', []))
        return spheres(flat[:len(flat) - len(flat) % SPHERE])

    def set_obstacles(self, centers, radii):
        """One set of ``obstacles``, as ``ros2 param set`` would send it."""
        self.sim.set(OBSTACLES, flat_spheres(centers, radii))

    def move_obstacle(self, i, center):
        c, r = self.obstacles()
        c[i] = center
        self.set_obstacles(c, r)

    def resize_obstacle(self, i, radius):
        c, r = self.obstacles()
        r[i] = radius
        self.set_obstacles(c, r)

    def add_obstacle(self, center=(0.0, 0.0, 1.0), radius=0.4):
        c, r = self.obstacles()
        self.set_obstacles(np.vstack([c, center]), np.append(r, radius))

    def remove_obstacle(self, i):
        c, r = self.obstacles()
        self.set_obstacles(np.delete(c, i, axis=0), np.delete(r, i))

    # --- curve animator ---------------------------------------------------------------------
    def toggle_curve_pause(self):
        self.anim.set('paused', not bool(self.anim.get('paused', False)))
