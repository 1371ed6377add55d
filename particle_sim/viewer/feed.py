"""Between the ROS thread and the render loop: decode raw particle bytes, newest frame wins.

No ROS and no GL imports. The ROS thread calls :meth:`Feed.on_cloud` (``particles/cloud``,
PointCloud2), :meth:`Feed.on_segments` (``particles/segments``, MarkerArray),
:meth:`Feed.on_scene` and :meth:`Feed.on_curve` with the raw CDR bytes of a subscription
(``raw=True``); decoding and the conversion to float32 draw data happen there, both particle
kinds into the same :class:`~particle_sim.viewer.render.geometry.Segments` at the cloud's
precision, so either topic draws the same picture. The render loop calls :meth:`Feed.take`,
which holds the lock only long enough to swap references, so drawing never waits for ROS.
The latched layers are decoded and built on a worker thread of their own, within caps
(:mod:`particle_sim.viewer.layers`), so a huge scene never stalls the particles.

Every refused message is counted per topic (:attr:`Feed.rejections`, the viewer's
``/diagnostics``) and warned about at most every 5 s per topic, with the count.
"""

import threading
import time

import numpy as np

from particle_sim.viewer.layers import Layers
from particle_sim.viewer.render.geometry import (
    LINE_LIST,
    Segments,
    segments_from_cloud,
    segments_from_markers,
)
from particle_sim.wire.cloud import decode_cloud
from particle_sim.wire.markers import decode_marker_array
from particle_sim.wire.reports import Failures, Rejections, Throttle, shorten

STALE_AFTER = 1.0  # [s] without particles before the viewer says "no data"
STARTUP_GRACE = 5.0  # [s] before the first frame: discovery and GL set-up take a few seconds


class Feed:
    """Newest decoded data per topic; ``warn(text)`` and ``info(text)`` report problems.

    ``topics`` are the particle topics drawn together (shards), clouds or segments, in the
    order they are drawn. Markers and clouds whose ``frame_id`` is not ``fixed_frame`` (or
    empty) are skipped with a warning. ``threaded_layers=False`` builds the latched layers in
    the calling thread (tests).
    """

    def __init__(self, topics, fixed_frame='map', warn=print, info=print,
                 clock=time.monotonic, decode=decode_marker_array, error=None,
                 threaded_layers=True):
        self.topics = list(topics)
        self.fixed_frame = fixed_frame
        self.warn, self.info, self.clock, self.decode = warn, info, clock, decode
        self.throttle = Throttle(5.0, clock)
        self.rejections = Rejections(warn, clock=clock, verb='rejected')
        self.failures = Failures(error or warn, info)
        self.layers = Layers(self._in_frame, self.rejections, self.failures,
                             threaded=threaded_layers, decode=decode)
        self._lock = threading.Lock()
        self._segments = {}      # topic -> (Segments, receive time)
        self._seg_version = 0
        self.started = clock()
        self.last_segments = None  # receive time of the newest decoded segments
        self.newest_stamp = None  # header stamp [s] of the frame decoded last, any topic
        self._stamp = None  # the stamp of the frame being decoded (ROS thread)
        self.frames = 0
        self._rejected_seen = {}   # rejections at the last status(), for the window's count
        self._was_stale = False
        self._live = frozenset()   # shards that were live at the last take()
        self._undrawn = set()      # topics whose decoded frame the render loop has not taken
        self._raw = {}             # topic -> (bytes, receive time) waiting for catch_up()
        self.received = 0
        self._arrival = {}         # topic -> time its newest bytes arrived
        self.last_arrival = None

    # --- ROS thread -------------------------------------------------------------------------
    @property
    def rejected(self):
        """Messages refused on every topic since start."""
        return self.rejections.total

    def _decode(self, topic, buf, decode=None, kind='MarkerArray'):
        try:
            return (decode or self.decode)(buf)
        except ValueError as e:  # CodecError is a ValueError
            self.rejections.reject(topic, f'rejected a malformed {kind} ({len(buf)} '
                                   f'bytes): {e}')
            return None

    def _frame_ok(self, frame_id):
        return frame_id in ('', self.fixed_frame) or frame_id.lstrip('/') == self.fixed_frame

    def _in_frame(self, topic, markers):
        keep = [m for m in markers if self._frame_ok(m.frame_id)]
        if len(keep) != len(markers) and self.throttle(('frame', topic)):
            others = sorted({m.frame_id for m in markers} - {m.frame_id for m in keep})
            shown = ', '.join(shorten(f, 40) for f in others[:5])
            more = f' and {len(others) - 5} more' if len(others) > 5 else ''
            self.warn(f'{topic}: skipping markers in frame(s) {shown}{more}; the viewer '
                      f'draws the fixed frame {self.fixed_frame!r} only')
        return keep

    @staticmethod
    def _segments_problem(markers, kept):
        """Why a segments message that decoded cannot be drawn, or None."""
        if markers and not kept:
            return 'every marker is in another frame than the fixed frame'
        lists = [m for m in kept if int(m.type) == LINE_LIST]
        if kept and not lists:
            return 'holds no LINE_LIST marker'
        for m in lists:
            n = len(m.points)
            if n % 2:
                return f'LINE_LIST {shorten(m.ns, 40)}/{int(m.id)} has an odd number of ' \
                    f'points ({n})'
            if len(m.colors) not in (0, n):
                return f'LINE_LIST {shorten(m.ns, 40)}/{int(m.id)} has {len(m.colors)} ' \
                    f'colours for {n} points'
        return None

    def on_segments(self, topic, buf):
        """Raw bytes of one segments message (MarkerArray). Decoded at once when the render
        loop has taken the last decoded frame of ``topic``; otherwise kept (newest wins) for
        :meth:`catch_up`, so a viewer drawing 10 frames/s does not decode 60 messages/s."""
        self._arrive(topic, buf, 'segments')

    def on_cloud(self, topic, buf):
        """Raw bytes of one cloud message (PointCloud2); as :meth:`on_segments`."""
        self._arrive(topic, buf, 'cloud')

    def _arrive(self, topic, buf, kind):
        now = self.clock()
        with self._lock:
            self.received += 1
            self._arrival[topic] = now
            self.last_arrival = now
            if topic in self._undrawn:
                self._raw[topic] = (buf, now, kind)
                return
            self._raw.pop(topic, None)
        self._decode_particles(topic, buf, now, kind)

    def catch_up(self):
        """Decode kept bytes for topics whose last frame was drawn (call a few times a second
        from the ROS thread: it matters when a publisher stops or sends slowly)."""
        with self._lock:
            todo = [(t, *rest) for t, rest in self._raw.items() if t not in self._undrawn]
            for t, *_ in todo:
                del self._raw[t]
        for topic, buf, at, kind in todo:
            self._decode_particles(topic, buf, at, kind)

    def _from_cloud(self, topic, buf):
        """(Segments or None, why it cannot be drawn or None) for one PointCloud2."""
        c = self._decode(topic, buf, decode_cloud, 'PointCloud2')
        if c is None:
            return None, None  # rejected already
        self._stamp = c.stamp_sec + 1e-9 * c.stamp_nanosec
        if not self._frame_ok(c.frame_id):
            return None, f'the cloud is in frame {shorten(c.frame_id, 40)!r}, not the fixed ' \
                f'frame {self.fixed_frame!r}'
        try:
            return segments_from_cloud(c), None
        except (ValueError, IndexError) as e:
            return None, str(e)

    def _from_markers(self, topic, buf):
        """(Segments or None, why it cannot be drawn or None) for one MarkerArray."""
        markers = self._decode(topic, buf)
        if markers is None:
            return None, None
        kept = self._in_frame(topic, markers)
        if kept:
            self._stamp = kept[0].stamp_sec + 1e-9 * kept[0].stamp_nanosec
        problem = self._segments_problem(markers, kept)
        if problem is not None:
            return None, problem
        try:
            return segments_from_markers(kept, canonical=True), None
        except (ValueError, IndexError) as e:
            return None, str(e)

    def _decode_particles(self, topic, buf, at, kind):
        self._stamp = None
        seg, problem = (self._from_cloud if kind == 'cloud' else self._from_markers)(topic, buf)
        if seg is not None and not np.isfinite(seg.points).all():
            seg, problem = None, 'points that are not finite (NaN or inf)'
        if problem is not None:
            self.rejections.reject(topic, f'rejected a {kind} frame ({len(buf)} bytes): '
                                   f'{problem}')
            return
        if seg is None:
            return
        with self._lock:
            self._segments[topic] = (seg, at)
            self._undrawn.add(topic)
            self._seg_version += 1
            self.last_segments = max(at, self.last_segments or at)
            if self._stamp is not None:
                self.newest_stamp = self._stamp
            self.frames += 1

    def on_scene(self, buf, topic='scene/markers'):
        self.layers.submit('scene', topic, buf)

    def on_curve(self, buf, topic='curve/markers'):
        self.layers.submit('constraints', topic, buf)

    # --- render thread ----------------------------------------------------------------------
    def take(self, seen_version):
        """(segments or None if unchanged since ``seen_version``, version, {layer: DrawList}).

        Shards whose data is older than :data:`STALE_AFTER` are left out while another shard
        is live, so a stopped shard's particles do not hang frozen in the air.
        """
        layers = self.layers.take()
        with self._lock:
            version = self._seg_version
            parts = dict(self._segments)
            arrival = dict(self._arrival)
            self._undrawn.clear()
        now = self.clock()
        live = {t: s for t, (s, _) in parts.items() if now - arrival[t] <= STALE_AFTER}
        if version == seen_version and frozenset(live) == self._live:
            return None, version, layers
        self._live = frozenset(live)
        use = live if live else {t: s for t, (s, _) in parts.items()}
        ordered = [use[t] for t in self.topics if t in use]
        return Segments.concat(ordered), version, layers

    def status(self, png_written=0, png_failed=0, output_dir=''):
        """(level, message, [(key, value)]) for the viewer's ``/diagnostics``: WARN while
        messages are refused, no data arrives, a layer fails to build or PNGs fail."""
        rejected = self.rejections.counts()
        since = self._rejected_seen
        self._rejected_seen = dict(rejected)
        fresh = sum(rejected.values()) - sum(since.values())
        now = self.clock()
        last = self.last_arrival
        age = now - (last if last is not None else self.started)
        problems = []
        if fresh:
            problems.append(f'{fresh} messages rejected in the last window')
        if age > STALE_AFTER and last is not None:
            problems.append(f'no particles for {age:.0f} s')
        if self.failures.failing():
            problems.append('failing: ' + ', '.join(self.failures.failing()))
        if png_failed and not png_written:
            problems.append(f'no PNG written ({png_failed} failed)')
        level = 'warn' if problems else 'ok'
        message = '; '.join(problems) or f'drawing {len(self.topics)} particle topic(s)'
        values = [('frames_received', self.received), ('frames_decoded', self.frames),
                  ('rejected_frames', sum(rejected.values()))]
        values += [(f'rejected_frames[{t}]', n) for t, n in sorted(rejected.items())]
        values += [('layers_built', self.layers.built), ('layer_failures', self.failures.total),
                   ('segments_age_s', f'{age:.2f}'),
                   ('particles_stamp', '' if self.newest_stamp is None else
                    f'{self.newest_stamp:.6f}'), ('png_written', png_written),
                   ('png_failed', png_failed), ('output_dir', output_dir)]
        return level, message, values

    def stale_for(self):
        """Seconds without segments once that exceeds :data:`STALE_AFTER` (before the first
        frame: :data:`STARTUP_GRACE`), else 0. Logs (throttled) while stale and once on
        recovery.
        """
        now = self.clock()
        # Arrival, not decoding, counts: bytes kept for catch_up() are data too.
        last = self.last_arrival
        since = now - (last if last is not None else self.started)
        if since <= (STALE_AFTER if last is not None else STARTUP_GRACE):
            if self._was_stale:
                self._was_stale = False
                self.info(f'particles arriving again on {", ".join(self.topics)}')
            return 0.0
        self._was_stale = True
        if self.throttle('stale'):
            self.warn(f'no data for {since:.0f} s on {", ".join(self.topics)}; '
                      'drawing the last frame')
        return since
