"""The latched layers (``scene/markers``, ``curve/markers``): checked and built off the ROS thread.

No ROS and no GL imports. The ROS thread hands over the raw bytes (:meth:`Layers.submit`, which
only looks at the size and the marker count); a worker thread decodes each message in arrival
order, applies it to the layer's :class:`~particle_sim.viewer.render.geometry.MarkerStore`
(ADD, DELETE, DELETEALL), checks the caps and builds the draw list; the render loop takes the
newest one (:meth:`Layers.take`). A 1M-point SPHERE_LIST therefore never stalls the ROS thread,
and the particles keep arriving while it is judged.

Caps (docs/viewer.md, "Limits"). A message that would take a layer over one of them is refused
whole with a throttled warning and counted; the layer keeps its last good markers:

- :data:`MAX_LAYER_BYTES` per message, :data:`MAX_LAYER_MARKERS` markers per message;
- :data:`MAX_LAYER_INSTANCES` mesh instances in a layer (each SPHERE, CUBE or CYLINDER, two per
  ARROW, one per point of a SPHERE_LIST, CUBE_LIST or POINTS);
- :data:`MAX_LAYER_LINE_POINTS` line vertices in a layer (LINE_LIST points, twice the points of
  a LINE_STRIP).

Measured on llvmpipe (1280x720, the project's 2-core VM under a load average of 12): redrawing
the static layers, which happens whenever the camera moves, costs about 50 us per small sphere
instance and 10 us per screen-crossing line vertex, so the caps keep a full redraw near one
second at worst; building the draw list of a capped layer takes under 50 ms.
"""

import threading
from typing import Callable, Deque, Dict, List, Optional, Tuple

from particle_sim.transport.worker import Worker
from particle_sim.viewer.render.geometry import (
    ARROW,
    CUBE,
    CUBE_LIST,
    CYLINDER,
    LINE_LIST,
    LINE_STRIP,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    DrawList,
    MarkerStore,
    build_drawlist,
)
from particle_sim.wire.markers import CDR_LE_HEADER, decode_marker_array
from particle_sim.wire.reports import Failures, Rejections

MAX_LAYER_BYTES = 16 << 20  # [bytes] of one scene or curve MarkerArray
MAX_LAYER_MARKERS = 10_000  # markers in one message
MAX_LAYER_INSTANCES = 20_000  # mesh instances in a layer
MAX_LAYER_LINE_POINTS = 200_000  # line vertices in a layer
MAX_PENDING = 16  # messages waiting for the worker; beyond, the oldest is dropped (counted)

LAYERS = ('scene', 'constraints')

Message = Tuple[str, str, object]  # (layer, topic, raw CDR bytes)


def cost(markers) -> Tuple[int, int]:
    """(mesh instances, line vertices) that drawing ``markers`` takes."""
    inst = lines = 0
    for m in markers:
        t, n = int(m.type), len(m.points)
        if t in (SPHERE, CUBE, CYLINDER):
            inst += 1
        elif t == ARROW:
            inst += 2
        elif t in (SPHERE_LIST, CUBE_LIST, POINTS):
            inst += n
        elif t == LINE_LIST:
            lines += n
        elif t == LINE_STRIP:
            lines += 2 * n
    return inst, lines


def capped(queue: Deque[Message], message: Message) -> List[Message]:
    """The layers' policy: every message is built in arrival order, but at most
    :data:`MAX_PENDING` wait; beyond, the oldest is dropped unread."""
    dropped = [queue.popleft()] if len(queue) >= MAX_PENDING else []
    queue.append(message)
    return dropped


def _marker_count(buf) -> Optional[int]:
    """The MarkerArray's marker count, read from its first 8 bytes (None: too short)."""
    if len(buf) < 8 or bytes(buf[:4]) != CDR_LE_HEADER:
        return None
    return int.from_bytes(bytes(buf[4:8]), 'little')


class Layers:
    """Stores, caps and draw lists of the latched layers; one worker thread builds them.

    ``in_frame(topic, markers)`` keeps the markers in the fixed frame; ``rejections`` counts
    refused messages per topic; ``failures`` reports an unexpected error in the worker (it
    carries on with the next message). With ``threaded=False`` :meth:`submit` builds at once
    (tests, tools).
    """

    def __init__(self, in_frame: Callable, rejections: Rejections, failures: Failures,
                 threaded: bool = True, decode=decode_marker_array) -> None:
        self.in_frame, self.rejections, self.failures = in_frame, rejections, failures
        self.decode = decode
        self.threaded = threaded
        self._stores = {name: MarkerStore() for name in LAYERS}
        self._lock = threading.Lock()  # the draw lists built and their count
        self._built: Dict[str, DrawList] = {}
        self.built = 0  # draw lists built since start
        self._worker: Worker[Message] = Worker(self._run, 'viewer-layers', admit=capped,
                                               batch=None)

    # --- ROS thread -------------------------------------------------------------------------
    def submit(self, layer: str, topic: str, buf) -> None:
        """Queue one message for ``layer``; refuses at once what is too big to look at."""
        size = len(buf)
        if size > MAX_LAYER_BYTES:
            self.rejections.reject(topic, f'refused a {size}-byte MarkerArray: over the '
                                   f'viewer\'s cap of {MAX_LAYER_BYTES} bytes per layer message')
            return
        count = _marker_count(buf)
        if count is not None and count > MAX_LAYER_MARKERS:
            self.rejections.reject(topic, f'refused a MarkerArray of {count} markers: over the '
                                   f'cap of {MAX_LAYER_MARKERS} per message')
            return
        if not self.threaded:
            self._process(layer, topic, buf)
            return
        for _, dropped, _ in self._worker.submit((layer, topic, buf)):
            self.rejections.reject(dropped, f'dropped a MarkerArray unread: more than '
                                   f'{MAX_PENDING} were waiting to be built')

    # --- render thread ----------------------------------------------------------------------
    def take(self) -> Dict[str, DrawList]:
        """{layer: DrawList} built since the last call."""
        with self._lock:
            built, self._built = self._built, {}
        return built

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until every queued message is built (tests); False on timeout."""
        return self._worker.wait_idle(timeout)

    def stop(self) -> None:
        self._worker.stop(2.0)

    # --- worker -----------------------------------------------------------------------------
    def _run(self, todo: List[Message]) -> None:
        """Worker thread: every message queued, in arrival order; a failure is reported per
        layer and the next message is built."""
        for layer, topic, buf in todo:
            try:
                self._process(layer, topic, buf)
                self.failures.ok('building ' + layer)
            except Exception as e:  # noqa: BLE001 - report once, go on with the next
                self.failures.failed('building ' + layer, repr(e))

    def _process(self, layer: str, topic: str, buf) -> None:
        try:
            markers = self.decode(buf)
        except ValueError as e:  # CodecError is a ValueError
            self.rejections.reject(topic, f'rejected a malformed MarkerArray ({len(buf)} '
                                   f'bytes): {e}')
            return
        store = self._stores[layer]
        trial = MarkerStore()
        trial.markers = dict(store.markers)
        if not trial.apply(markers):
            return
        inst, lines = cost(trial.markers.values())
        if inst > MAX_LAYER_INSTANCES or lines > MAX_LAYER_LINE_POINTS:
            self.rejections.reject(
                topic, f'refused a MarkerArray that would make the {layer} layer '
                f'{inst} mesh instances and {lines} line vertices (caps: '
                f'{MAX_LAYER_INSTANCES} and {MAX_LAYER_LINE_POINTS}); keeping the last '
                'good markers')
            return
        try:
            dl = build_drawlist(self.in_frame(topic, list(trial.markers.values())))
        except (ValueError, IndexError) as e:
            self.rejections.reject(topic, f'rejected markers: {e}')
            return
        store.markers = trial.markers
        with self._lock:
            self._built[layer] = dl
            self.built += 1
