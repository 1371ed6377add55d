"""The ``viewer`` node: draws the simulator's and the animator's markers and steers both.

A thin ROS adapter around :class:`~particle_sim.viewer.app.ViewerApp`. The animation loop owns
the main thread (GLFW needs it); a ROS executor spins in a background thread, receives the
MarkerArrays as raw CDR bytes and decodes them with the package's numpy codec
(:class:`~particle_sim.viewer.feed.Feed`); the newest frame wins.

Subscribes (relative names): every topic in ``cloud_topics`` (default ``particles/cloud``,
PointCloud2) and in ``segment_topics`` (MarkerArray; none by default), ``scene/markers`` and
``curve/markers`` (transient-local). Publishes its status on ``/diagnostics`` once a second
(``<node>: viewer``): frames received, drawn and rejected per topic, PNGs written and failed.

``output_dir`` is created and probed at start-up (one line and exit status 2 if it cannot be
written); a change at run time must stay inside ``output_roots`` and be writable. A headless
viewer that wrote no PNG because writing failed exits with status 1.
"""

import os
import sys
import threading

from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from particle_sim.ros import deps, params
from particle_sim.ros.diagnostics import Diagnostics
from particle_sim.ros.launch_plan import has_display
from particle_sim.ros.node_main import StartupError, run
from particle_sim.ros.viewer_params import SETTINGS, SPECS, particle_topics
from particle_sim.transport import qos
from particle_sim.transport.files import Roots
from particle_sim.viewer import output
from particle_sim.viewer.app import Settings, ViewerApp
from particle_sim.viewer.controls import Controls
from particle_sim.viewer.feed import Feed
from particle_sim.wire.reports import shorten

NO_PNG = 1  # exit status of a headless run that could write no PNG


class ViewerNode(Node):
    def __init__(self):
        super().__init__('viewer')
        self.values = params.declare(self, SPECS)
        # Every package a frame needs, now: PIL writes the PNGs (headless) and screenshots;
        # a window needs glfw and the panel imgui (without a display the context says to use
        # headless:=true instead).
        deps.require('PIL')
        if not self.values['headless'] and has_display(os.environ):
            deps.require('glfw', 'imgui_bundle')
        self.settings = Settings(**{k: self.values[k] for k in SETTINGS})
        self.roots = Roots(self.values['output_roots'], 'output_roots')
        params.install(self, SPECS, self.values, validate=self._validate, apply=self._apply)
        log = self.get_logger()
        clouds, segments = particle_topics(self.values['cloud_topics'],
                                           self.values['segment_topics'])
        if not clouds and not segments:
            raise StartupError('cloud_topics and segment_topics are both empty: give at least '
                               'one particle topic')
        out = self.values['output_dir']
        try:
            output.prepare(out)
        except (OSError, ValueError) as e:
            raise StartupError(f'output_dir {out}: cannot write PNGs there: '
                               f'{e.strerror if isinstance(e, OSError) else e}') from None
        self.roots.add(out)  # the operator chose it: it and its subfolders stay allowed
        self.feed = Feed(clouds + segments, self.values['fixed_frame'], warn=log.warning,
                         info=log.info, error=log.error)
        self.subs = [self.create_subscription(
            PointCloud2, t, lambda buf, t=t: self.feed.on_cloud(t, buf), qos.CLOUD_READER,
            raw=True) for t in clouds]
        self.subs += [self.create_subscription(
            MarkerArray, t, lambda buf, t=t: self.feed.on_segments(t, buf), qos.SEGMENTS,
            raw=True) for t in segments]
        log.info(f'drawing particles from {", ".join(clouds + segments)}')
        self.subs.append(self.create_subscription(
            MarkerArray, 'scene/markers', self.feed.on_scene, qos.LATCHED, raw=True))
        self.subs.append(self.create_subscription(
            MarkerArray, 'curve/markers', self.feed.on_curve, qos.LATCHED, raw=True))
        self.catch_up_timer = self.create_timer(0.05, self.feed.catch_up)
        self.diagnostics = Diagnostics(self)
        self.create_timer(1.0, self._publish_diagnostics)
        self.controls = Controls(self, self.values['simulator_node'],
                                 self.values['animator_node'])
        from particle_sim.viewer.render.context import ContextError

        try:
            self.app = ViewerApp(self.settings, self.feed, self.controls,
                                 set_param=self.set_own, log=log.info, warn=log.warning)
        except ContextError as e:
            raise StartupError(str(e)) from None

    def _validate(self, candidate, changed):
        """On set: a new output_dir must lie in output_roots and be writable (nothing is
        created until a PNG is written)."""
        if 'output_dir' not in changed:
            return None
        path = changed['output_dir']
        if self.roots.resolve(path) is None:
            return self.roots.refusal('output_dir', path)
        problem = output.writable_problem(path)
        return f'output_dir {shorten(path)}: {problem}' if problem else None

    def _publish_diagnostics(self):
        app = getattr(self, 'app', None)
        level, message, values = self.feed.status(
            png_written=app.png_written if app else 0, png_failed=app.png_failed if app else 0,
            output_dir=self.settings.output_dir)
        self.diagnostics.publish(f'{self.get_fully_qualified_name()}: viewer', 'particle_sim',
                                 level, message, values)

    def _apply(self, values, changed):
        """Post set: the render loop reads the settings every frame."""
        for name, value in changed.items():
            if name in SETTINGS:
                setattr(self.settings, name, value)

    def set_own(self, name, value):
        """A key or panel change of one of our own parameters (validated like any other)."""
        result = self.set_parameters([Parameter(name, value=value)])[0]
        if not result.successful:
            self.get_logger().warning(f'{name}: {result.reason}')

    def close(self):
        self.feed.layers.stop()
        self.app.close()
        a = self.app
        if self.settings.headless:
            self.get_logger().info(f'wrote {a.png_written} PNG frames to '
                                   f'{self.settings.output_dir}'
                                   + (f', {a.png_failed} failed' if a.png_failed else ''))

    def exit_status(self):
        """0, or :data:`NO_PNG` when a headless run wrote nothing because writing failed."""
        a = getattr(self, 'app', None)
        if a is not None and self.settings.headless and a.png_failed and not a.png_written:
            return NO_PNG
        return 0


class FrameLoopExecutor:
    """For :func:`~particle_sim.ros.node_main.run`: ROS spins in a background thread, and each
    ``spin_once`` runs one frame of the animation loop in the calling (main) thread."""

    def __init__(self, frame):
        from rclpy.executors import SingleThreadedExecutor

        self.frame = frame
        self.ros = SingleThreadedExecutor()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='ros-executor', daemon=True)

    def _spin(self):
        while not self._stop.is_set():
            self.ros.spin_once(timeout_sec=0.05)

    def add_node(self, node):
        self.ros.add_node(node)
        self._thread.start()

    def spin_once(self, timeout_sec=None):
        self.frame()

    def shutdown(self, timeout_sec=None):
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_sec)
        self.ros.shutdown(timeout_sec=timeout_sec)


def main(args=None):
    holder = {}

    def make():
        holder['node'] = ViewerNode()
        return holder['node']

    status = run(make, args,
                 executor_factory=lambda: FrameLoopExecutor(lambda: holder['node'].app.frame()),
                 on_stop=lambda node: node.close(),
                 until=lambda node: node.app.done, profile='reader', specs=SPECS,
                 summary=__doc__)
    node = holder.get('node')
    if status == 0 and node is not None and node.exit_status():
        print(f'viewer: error: no PNG could be written to {node.settings.output_dir} '
              f'({node.app.png_failed} tries failed)', file=sys.stderr)
        return node.exit_status()
    return status


if __name__ == '__main__':
    raise SystemExit(main())
