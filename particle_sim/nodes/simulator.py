"""The ``simulator`` node: steps the physics core at ``step_rate`` and publishes what viewers need.

Wiring only. The stepper thread (:mod:`particle_sim.simulation.stepper`) steps on the steady
clock; the kernel writes ``particles/segments`` straight into a reused CDR frame, the step is
encoded into a reused ``particles/cloud`` frame, each only while its topic has subscribers, and
each topic's sender thread publishes its frame while the next step runs, never holding the
stepper up (transport/frame_pipe.py). The executor
thread only handles parameters, setpoints, the services and the 1 Hz ``/diagnostics`` timer.
Parameter changes (post-set) and setpoints are stored as latest values (simulation/inputs.py)
and applied at the start of the next step, so a setpoint storm cannot queue up work; a change
wakes the stepper, so a new rate counts at once. Setpoints are judged by the rule of
simulation/intake.py (finite, within the scene bound, mass > 0) and every refusal is counted
per topic in ``/diagnostics``. A ``particle_count`` that does not fit in memory
(simulation/memory.py) is refused, at start-up and on set, with the bytes it would take.

The services ``~/reset``, ``~/step`` and ``~/burst`` (``std_srvs/srv/Trigger``) hand a
request to the stepper thread, which owns the physics state, and answer once it has been
carried out and its frame queued (simulation/requests.py); they have a callback group of
their own.
"""

import os

from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from particle_sim.core.system import ParticleSystem
from particle_sim.ros import params
from particle_sim.ros.diagnostics import Diagnostics
from particle_sim.ros.node_main import StartupError, run
from particle_sim.ros.simulator_params import REPLACED, SPECS, SPHERE
from particle_sim.simulation import memory
from particle_sim.simulation.inputs import Inputs, to_sim_params
from particle_sim.simulation.intake import Intake
from particle_sim.simulation.outputs import CloudOutput, SegmentsOutput
from particle_sim.simulation.stepper import Stepper
from particle_sim.transport import qos, tuning
from particle_sim.transport.frame_pipe import FramePipe
from particle_sim.transport.raw_publish import RawPublisher
from particle_sim.wire import cloud, segment_frame
from particle_sim.wire.reports import Failures

REQUEST_TIMEOUT = 5.0  # [s] a service waits this long for the stepper (normally < 1 step)


class SimulatorNode(Node):
    """Wraps :class:`particle_sim.core.system.ParticleSystem`; see docs/simulator.md."""

    def __init__(self):
        super().__init__('simulator')
        self.values = params.declare(self, SPECS, REPLACED)
        self._validated = None  # (changed, SimParams) of the batch the on-set check passed
        # Judge the start-up values with the same messages as a live set, before building.
        params.install(self, SPECS, self.values, validate=self._validate, apply=self._apply)
        v = self.values
        problem = memory.count_problem(v['particle_count'])
        if problem:
            raise StartupError(problem)
        try:
            # With the EventsExecutor a setpoint storm needs no nap (see Inputs).
            self.inputs = Inputs(v, nap_in_storms=executor_name() == 'single')
            system = ParticleSystem(v['particle_count'], self.inputs.base, seed=v['seed'],
                                    backend=v['backend'])
        except ValueError as e:
            raise StartupError(str(e)) from None

        log = self.get_logger()
        # The stepper and both sender threads report into one count (/diagnostics).
        self.failures = Failures(log.error, log.info)
        self.seg_pub = self.create_publisher(MarkerArray, 'particles/segments', qos.SEGMENTS)
        self.cloud_pub = self.create_publisher(PointCloud2, 'particles/cloud', qos.CLOUD)
        # Each topic's frames go out from its own sender thread while the next step runs.
        self._pipes = [self._pipe('particles/segments', self.seg_pub, segment_frame.reuse),
                       self._pipe('particles/cloud', self.cloud_pub, cloud.reuse)]
        outputs = [SegmentsOutput(self._pipes[0], self.seg_pub.get_subscription_count),
                   CloudOutput(self._pipes[1], self.cloud_pub.get_subscription_count)]
        self.scene_pub = self.create_publisher(MarkerArray, 'scene/markers', qos.LATCHED)
        self.diagnostics = Diagnostics(self)
        self.stepper = Stepper(
            system, self.inputs, outputs, stamp=self._stamp,
            publish_scene=self.scene_pub.publish, log_error=log.error, log_info=log.info,
            failures=self.failures)
        self.intake = Intake(self.inputs, log.warning, self.stepper.note_setpoint)
        # Vector3Stamped has PointStamped's wire layout: header, then three float64.
        for key, kind in (('emitter', PointStamped), ('attractor', PointStamped),
                          ('mass', Float64), ('ejection', Vector3Stamped)):
            self.create_subscription(kind, f'setpoints/{key}',
                                     lambda b, k=key: self.intake.take(k, b), qos.SETPOINTS,
                                     raw=True)
        self.create_timer(1.0, self._publish_diagnostics)
        services = MutuallyExclusiveCallbackGroup()
        for name, callback in (('reset', self._on_reset), ('step', self._on_step),
                               ('burst', self._on_burst)):
            self.create_service(Trigger, f'~/{name}', callback, callback_group=services)
        self.stepper.start()
        self.get_logger().info(
            f'stepping {system.count} particles at {v["step_rate"]:g} Hz, '
            f'{len(v["obstacles"]) // SPHERE} obstacles, backend {system.backend}')

    def _pipe(self, topic, publisher, make):
        raw = RawPublisher(publisher, log=self.get_logger().warning)
        return FramePipe(raw.publish, make,
                         on_error=lambda e: self.failures.failed(f'{topic} publish', repr(e)),
                         on_sent=lambda: self.failures.ok(f'{topic} publish'),
                         name=f'{topic.rsplit("/", 1)[-1]}-sender')

    # --- parameters (executor thread) --------------------------------------------------------

    def _validate(self, candidate, changed):
        """On set: build the physics parameters, so a bad mix is refused, and check that a new
        particle count fits in memory; nothing changes.

        The result is kept for the post-set callback of the same batch, which would build
        the same SimParams again (33 us, a tenth of a set's Python time in a storm).
        """
        if 'particle_count' in changed:
            problem = memory.count_problem(changed['particle_count'], self.stepper.system.count)
            if problem:
                return problem
        try:
            self._validated = (dict(changed), to_sim_params(candidate))
        except ValueError as e:
            return str(e)
        return None

    def _apply(self, values, changed):
        """Post set: the stepper takes the new values at its next step, woken now."""
        done, self._validated = self._validated, None
        base = done[1] if done is not None and done[0] == changed else None
        self.inputs.set_parameters(values, changed, base)
        self.stepper.wake()

    # --- services (executor thread; the stepper carries them out) ----------------------------

    def _on_reset(self, request, response):
        return self._answer(response, 'reset', seed=self.values['seed'])

    def _on_step(self, request, response):
        return self._answer(response, 'step')

    def _on_burst(self, request, response):
        v = self.values
        return self._answer(response, 'burst', count=v['burst_count'],
                            position=list(v['burst_position']),
                            velocity=list(v['burst_velocity']), spread=v['burst_spread'])

    def _answer(self, response, kind, **args):
        ok, message = self.stepper.requests.submit(kind, **args).wait(REQUEST_TIMEOUT)
        response.success, response.message = ok, message
        if ok:  # two call sites: rclpy refuses one site logging at two severities
            self.get_logger().info(f'~/{kind}: {message}')
        else:
            self.get_logger().warning(f'~/{kind}: {message}')
        return response

    # --- what the stepper and the timer need -------------------------------------------------

    def _stamp(self):
        t = self.get_clock().now().seconds_nanoseconds()
        return int(t[0]), int(t[1])

    def _publish_diagnostics(self):
        level, message, values = self.stepper.report()
        self.diagnostics.publish(f'{self.get_fully_qualified_name()}: physics', 'particle_sim',
                                 level, message, values + self.intake.report())

    def stop(self):
        """Stop the stepper and then the sender threads (idempotent). Also for a node whose
        constructor failed: Kilted's rclpy destroys it at shutdown too."""
        stepper = getattr(self, 'stepper', None)
        if stepper is not None:
            stepper.stop()
        for pipe in getattr(self, '_pipes', ()):
            pipe.stop()

    def destroy_node(self):
        self.stop()
        return super().destroy_node()


def executor_name():
    """``events`` (the default) or ``single``, from PARTICLE_SIM_EXECUTOR."""
    return 'single' if os.environ.get('PARTICLE_SIM_EXECUTOR', 'events') == 'single' \
        else 'events'


def executor_factory():
    """rclpy's EventsExecutor (C++, no wait set rebuilt per callback: a parameter set costs
    a third less CPU), unless PARTICLE_SIM_EXECUTOR=single."""
    if executor_name() == 'single':
        return None
    from rclpy.experimental import EventsExecutor

    return EventsExecutor


def main(args=None):
    return run(SimulatorNode, args=args, on_stop=lambda node: node.stop(),
               executor_factory=executor_factory(),
               switch_interval=tuning.SWITCH_INTERVAL, specs=SPECS, summary=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
