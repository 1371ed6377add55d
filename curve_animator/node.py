"""The ``curve_animator`` node: moves emitter, attractor and mass along a closed Bezier curve.

Each tick (``rate`` per second) t advances by ``t_increment`` (unless ``paused``) and the
point is published on ``setpoints/<channel>`` for each channel the file carries: emitter and
attractor as ``geometry_msgs/PointStamped`` (one stamp per tick) [m], mass as
``std_msgs/Float64`` [kg], ejection as ``geometry_msgs/Vector3Stamped`` [m/s].
``curve/markers`` (transient-local) shows the inputs, control points and curve (decimated for
big files, encoded by the package's CDR codec).
``~/reset`` (``std_srvs/srv/Trigger``) puts the animation back to t = 0 and publishes that
point at once.

Curve files are loaded off the executor thread (:mod:`curve_animator.loading`), so the ticks
never wait for one. A ``curve_file`` set is judged at once: the path must lie in
``curve_roots`` (else the reason names the roots and nothing about the file) and be a regular
file of at most 10 MB; a small file (up to :data:`SYNC_PARSE_BYTES`) is parsed in the set
itself, so its ``path:line`` error is the refusal. A bigger one is accepted and loaded in the
background; the curve switches when it is ready, or, if it turns out bad, the error is logged
and ``curve_file`` is set back to the running curve. The file is polled about once a second
for changes on disk; a bad new version is logged once and ignored.
"""

import os

import rclpy.node
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from curve_animator import bezier, curve_file, loading, markers
from curve_animator.params import SPECS
from particle_sim.ros import params
from particle_sim.ros.node_main import StartupError, run
from particle_sim.transport import qos
from particle_sim.transport.dds import config_path
from particle_sim.transport.files import Roots

POLL_PERIOD = 1.0  # [s] how often the file is checked for changes on disk
SYNC_PARSE_BYTES = 64 * 1024  # files up to this size are parsed in the set (~1000 sets, ~10 ms)
MESSAGE_TYPES = {'emitter': PointStamped, 'attractor': PointStamped, 'mass': Float64,
                 'ejection': Vector3Stamped}


def resolve(path):
    """The file ``path`` names: as given, or a bare name from the installed curves folder."""
    return curve_file.resolve(path, config_path('curves'))


file_key = loading.file_key


class Animation:
    """A loaded curve and where the animation is on it; no ROS."""

    def __init__(self, loaded, delta, position=(0, 0.0)):
        self.loaded = loaded
        self.path, self.key = loaded.path, loaded.key
        self.channels, self.slices, self.coeffs = loaded.channels, loaded.slices, loaded.coeffs
        segment, t = position
        if segment >= len(self.coeffs):
            segment, t = 0, 0.0
        self.stepper = bezier.ForwardStepper(self.coeffs, delta, segment, t)

    def reset(self, delta):
        """Back to the start of the curve: segment 0, t = 0."""
        self.stepper = bezier.ForwardStepper(self.coeffs, delta, 0, 0.0)

    def value(self, evaluation):
        """The current point, shape (k,), by forward differences or direct evaluation."""
        if evaluation == 'direct':
            return bezier.evaluate(self.coeffs, self.stepper.segment, self.stepper.t)
        return self.stepper.value


class CurveAnimator(rclpy.node.Node):
    def __init__(self):
        super().__init__('curve_animator')
        self.values = params.declare(self, SPECS)
        self.roots = Roots(self.values['curve_roots'], 'curve_roots')
        start_path = resolve(self.values['curve_file'])
        # The operator chose this file: its folder stays allowed for later sets.
        self.roots.add(os.path.dirname(os.path.abspath(start_path)))
        self.roots.add(os.path.dirname(os.path.realpath(start_path)))
        self._validated = None  # (value, Loaded) parsed by the on-set check of this batch
        self._reverting = False
        params.install(self, SPECS, self.values, validate=self._validate, apply=self._apply)
        try:
            self.anim = Animation(loading.load(self._locate(start_path)),
                                  self.values['t_increment'])
        except curve_file.CurveFileError as e:
            raise StartupError(str(e)) from None
        self._curve_value = self.values['curve_file']  # the value that made self.anim
        self._bad_key = False  # the file_key of the on-disk version last reported as bad
        self._pubs = {}
        self._markers_pub = self.create_publisher(MarkerArray, 'curve/markers', qos.LATCHED)
        self._sync_publishers()
        self._tick_timer = self.create_timer(1.0 / self.values['rate'], self._tick)
        self._poll_timer = self.create_timer(POLL_PERIOD, self._poll)
        self._loaded_gc = self.create_guard_condition(self._on_loaded)
        self.loader = loading.Loader(self._loaded_gc.trigger)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self._publish_markers()
        self.get_logger().info(
            f'animating {self.anim.path}: {len(self.anim.coeffs)} segments, channels '
            + ', '.join(self.anim.channels))

    def _locate(self, value):
        """The real path a ``curve_file`` value names inside the roots, or None.

        A bare name is looked for in the working directory, then in the installed curves;
        only candidates inside the roots are ever looked at.
        """
        candidates = [value]
        if os.path.basename(value) == value:
            candidates.append(config_path('curves', value))
        inside = [r for r in (self.roots.resolve(c) for c in candidates) if r is not None]
        return next((r for r in inside if os.path.exists(r)), inside[0] if inside else None)

    def _validate(self, candidate, changed):
        """On set: a new curve file must lie in the roots and be a regular file of at most
        10 MB; a small one must parse too (``path:line: what`` otherwise)."""
        self._validated = None
        if 'curve_file' not in changed or self._reverting:
            return None
        value = changed['curve_file']
        path = self._locate(value)
        if path is None:
            return self.roots.refusal('curve_file', value)
        try:
            if curve_file.size(path) <= SYNC_PARSE_BYTES:
                self._validated = (value, loading.load(path))
        except curve_file.CurveFileError as e:
            return str(e)
        return None

    def _apply(self, values, changed):
        """Post set: switch to (or start loading) the curve, retime the ticks, republish the
        markers."""
        done, self._validated = self._validated, None
        if 'curve_file' in changed and not self._reverting:
            value = changed['curve_file']
            if done is not None and done[0] == value:
                self._switch(done[1], value)
            else:
                path = self._locate(value)
                self.loader.submit('set', path, value)
                self.get_logger().info(f'loading {path} in the background; the curve '
                                       'switches when it is ready')
        if 't_increment' in changed:
            self.anim.stepper.set_delta(values['t_increment'])
        if 'rate' in changed:
            # The new timer first: if it cannot be made, the old one keeps ticking.
            old, self._tick_timer = self._tick_timer, self.create_timer(
                1.0 / values['rate'], self._tick)
            old.cancel()
            self.destroy_timer(old)
        if changed.keys() & {'frame_id', 'show_constraints'}:
            self._publish_markers()

    def _switch(self, loaded, value=None):
        """Animate ``loaded`` from the current segment and t (executor thread)."""
        s = self.anim.stepper
        self.anim = Animation(loaded, self.values['t_increment'], (s.segment, s.t))
        self._bad_key = False
        if value is not None:
            self._curve_value = value
        self._sync_publishers()
        self._publish_markers()

    def _on_loaded(self):
        """A background load finished: switch to it, or report it and keep the curve."""
        for job in self.loader.take():
            log = self.get_logger()
            if job.token != self.loader.latest or (job.kind == 'poll'
                                                   and job.path != self.anim.path):
                continue  # a newer request supersedes it
            if job.error is None:
                self._switch(job.result, job.value if job.kind == 'set' else None)
                verb = 'switched to' if job.kind == 'set' else 'reloaded'
                log.info(f'{verb} {job.path}: {len(self.anim.coeffs)} segments (loaded in '
                         f'{job.result.seconds:.2f} s)')
            elif job.kind == 'poll':
                self._bad_key = job.key
                log.error(f'{job.error}; keeping the previous curve')
            else:
                log.error(f'{job.error}; keeping {self.anim.path} (curve_file set back)')
                self._set_back()

    def _set_back(self):
        """Put ``curve_file`` back to the curve that runs, without loading it again."""
        self._reverting = True
        try:
            self.set_parameters([Parameter('curve_file', value=self._curve_value)])
        finally:
            self._reverting = False

    def _sync_publishers(self):
        for name in list(self._pubs):
            if name not in self.anim.channels:
                self.destroy_publisher(self._pubs.pop(name))
        for name in self.anim.channels:
            if name not in self._pubs:
                self._pubs[name] = self.create_publisher(
                    MESSAGE_TYPES[name], f'setpoints/{name}', qos.SETPOINTS)

    def _publish_markers(self):
        v = self.values
        stamp = self.get_clock().now().seconds_nanoseconds()
        self._markers_pub.publish(markers.encode(self.anim.loaded.drawn, v['frame_id'],
                                                 (int(stamp[0]), int(stamp[1])),
                                                 v['show_constraints']))

    def _on_reset(self, request, response):
        """t back to 0 on the first segment; the point there goes out now, the next tick
        moves on from it (or, paused, repeats it)."""
        self.anim.reset(self.values['t_increment'])
        self._publish_point()
        response.success = True
        response.message = (f't = 0 on segment 0 of {len(self.anim.coeffs)} '
                            f'({self.anim.path})')
        self.get_logger().info(f'~/reset: {response.message}')
        return response

    def _tick(self):
        if not self.values['paused']:
            self.anim.stepper.step()
        self._publish_point()

    def _publish_point(self):
        point = self.anim.value(self.values['evaluation'])
        stamp = self.get_clock().now().to_msg()
        for name, pub in self._pubs.items():
            x = point[self.anim.slices[name]]
            msg = MESSAGE_TYPES[name]()
            if name == 'mass':
                msg.data = float(x[0])
            else:
                msg.header.stamp, msg.header.frame_id = stamp, self.values['frame_id']
                vec = msg.point if name != 'ejection' else msg.vector
                vec.x, vec.y, vec.z = float(x[0]), float(x[1]), float(x[2])
            pub.publish(msg)

    def _poll(self):
        key = loading.file_key(self.anim.path)  # None while the file is missing
        if key == self.anim.key or key == self._bad_key or self.loader.pending():
            return  # unchanged, already reported, or a load is under way
        self.loader.submit('poll', self.anim.path, key=key)

    def destroy_node(self):
        loader = getattr(self, 'loader', None)
        if loader is not None:
            loader.stop()
        return super().destroy_node()


def main(args=None):
    return run(CurveAnimator, args, profile='udp', specs=SPECS, summary=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
