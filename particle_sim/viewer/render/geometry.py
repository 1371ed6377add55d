"""Marker records to draw batches: pure numpy, no GL and no ROS.

A *marker record* is any object with the fields of ``visualization_msgs/Marker`` that the
codec returns: ``frame_id, ns, id, type, action``, ``position`` (3,), ``orientation`` (4,)
as x y z w, ``scale`` (3,), ``color`` (4,) RGBA in [0, 1], ``points`` (K, 3) [m], ``colors``
(K, 4) and ``text``.

Meshes are drawn as instances of unit shapes: a sphere of diameter 1, a cube of side 1, a
cylinder of diameter 1 and height 1 along z, and a cone (base diameter 1 at z = -0.5, apex at
z = +0.5). An instance row is float32 (20,): the column-major model matrix, then RGBA.
"""

from dataclasses import dataclass, field

import numpy as np

from particle_sim.core.colors import TAIL_ALPHA, TAIL_RGB
from particle_sim.core.quantize import quantize, starts
from particle_sim.wire import cloud as pc2
from particle_sim.wire.markers import (  # the Marker type and action constants, defined once
    ARROW,
    CUBE,
    CUBE_LIST,
    CYLINDER,
    DELETE,
    DELETEALL,
    LINE_LIST,
    LINE_STRIP,
    POINTS,
    SPHERE,
    SPHERE_LIST,
    TEXT_VIEW_FACING,
)

SHAPES = ('sphere', 'cube', 'cylinder', 'cone')


@dataclass
class DrawList:
    """What a set of markers looks like: mesh instances, line vertex pairs, labels.

    ``instances[shape]`` is float32 (I, 20); ``line_points`` float32 (2L, 3) and
    ``line_colors`` float32 (2L, 4) are GL_LINES pairs; ``labels`` is [(position (3,), text)].
    """

    instances: dict = field(default_factory=lambda: {s: np.zeros((0, 20), np.float32)
                                                     for s in SHAPES})
    line_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    line_colors: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), np.float32))
    labels: list = field(default_factory=list)

    def bounds(self):
        """(lo (3,), hi (3,)) of everything drawn, or None when empty."""
        pts = [self.line_points]
        for rows in self.instances.values():
            if len(rows):
                centre = rows[:, 12:15]
                half = 0.5 * np.linalg.norm(rows[:, 0:12].reshape(-1, 3, 4)[:, :, :3], axis=2)
                half = half.max(axis=1, keepdims=True)
                pts += [centre - half, centre + half]
        pts = [p for p in pts if len(p)]
        if not pts:
            return None
        allp = np.concatenate(pts)
        return allp.min(axis=0), allp.max(axis=0)


@dataclass
class Segments:
    """Particle motion segments: ``points`` float32 (2N, 3) before/after pairs [m], ``colors``
    float32 (2N, 4). ``heads`` (the after-step positions) is the strided view ``points[1::2]``."""

    points: np.ndarray
    colors: np.ndarray

    @property
    def count(self):
        return len(self.points) // 2

    @staticmethod
    def empty():
        return Segments(np.zeros((0, 3), np.float32), np.zeros((0, 4), np.float32))

    @staticmethod
    def concat(parts):
        parts = [p for p in parts if p is not None and p.count]
        if not parts:
            return Segments.empty()
        if len(parts) == 1:
            return parts[0]
        return Segments(np.concatenate([p.points for p in parts]),
                        np.concatenate([p.colors for p in parts]))


def quat_matrix(q):
    """Rotation (3, 3) of the quaternion ``q`` = (x, y, z, w); an all-zero q is identity."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    if n < 1e-12:
        return np.identity(3)
    s = 2.0 / n
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


def _pose(m):
    return quat_matrix(m.orientation), np.asarray(m.position, np.float64)


def _is_identity(rot, pos):
    return not pos.any() and np.allclose(rot, np.identity(3))


def _to_frame(points, rot, pos):
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if _is_identity(rot, pos):
        return pts
    return pts @ rot.T + pos


def _point_colors(m, n):
    cols = np.asarray(m.colors, np.float32).reshape(-1, 4)
    if len(cols) == n:
        return cols
    return np.broadcast_to(np.asarray(m.color, np.float32), (n, 4))


def _instance(basis, centre, color):
    """One instance row: ``basis`` (3, 3) columns are the scaled local axes."""
    return _instances(basis, np.asarray(centre, np.float64)[None],
                      np.asarray(color, np.float64)[None])[0]


def _instances(basis, centres, colors):
    """Rows (K, 20) float32 for K instances sharing ``basis`` (3, 3): the column-major model
    matrix, then RGBA. ``centres`` (K, 3) [m], ``colors`` (K, 4). One numpy pass: a 1M-point
    SPHERE_LIST takes about 0.1 s, where a row per point in Python took 9 s."""
    rows = np.zeros((len(centres), 20), np.float32)
    rows[:, 0:12] = np.vstack([np.asarray(basis, np.float64), np.zeros((1, 3))]).T.ravel()
    rows[:, 12:15] = centres
    rows[:, 15] = 1.0
    rows[:, 16:20] = colors
    return rows


def _axis_basis(direction, diameter, length):
    """Basis whose z column is ``direction`` (unit) times ``length``, x and y ``diameter``."""
    w = direction
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    return np.column_stack([u * diameter, v * diameter, w * length])


def _arrow(m, rot, pos, color, out):
    pts = np.asarray(m.points, np.float64).reshape(-1, 3)
    scale = np.asarray(m.scale, np.float64)
    if len(pts) >= 2:
        a, b = _to_frame(pts[:2], rot, pos)
        shaft_d, head_d, head_l = scale[0], scale[1], scale[2]
    else:
        a = pos
        b = pos + rot[:, 0] * scale[0]
        shaft_d, head_d, head_l = scale[1], scale[1] * 2.0, 0.0
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return
    d /= length
    head_l = min(head_l if head_l > 0 else 0.25 * length, length)
    head_d = head_d if head_d > 0 else 2.0 * shaft_d
    shaft_l = length - head_l
    if shaft_l > 0 and shaft_d > 0:
        out['cylinder'].append(_instance(_axis_basis(d, shaft_d, shaft_l),
                                         a + d * shaft_l / 2, color)[None])
    out['cone'].append(_instance(_axis_basis(d, head_d, head_l), b - d * head_l / 2,
                                 color)[None])


def build_drawlist(markers):
    """A :class:`DrawList` from marker records (already filtered to the visible ones)."""
    inst = {s: [] for s in SHAPES}
    line_pts, line_cols, labels = [], [], []
    for m in markers:
        rot, pos = _pose(m)
        color = np.asarray(m.color, np.float64)
        scale = np.asarray(m.scale, np.float64)
        t = int(m.type)
        if t in (SPHERE, CUBE, CYLINDER):
            shape = {SPHERE: 'sphere', CUBE: 'cube', CYLINDER: 'cylinder'}[t]
            inst[shape].append(_instance(rot * scale, pos, color)[None])
        elif t in (SPHERE_LIST, CUBE_LIST, POINTS):
            pts = _to_frame(m.points, rot, pos)
            cols = _point_colors(m, len(pts))
            shape = 'cube' if t == CUBE_LIST else 'sphere'
            basis = rot * (scale if t != POINTS else np.array([scale[0], scale[0], scale[0]]))
            inst[shape].append(_instances(basis, pts, cols))
        elif t in (LINE_LIST, LINE_STRIP):
            pts = _to_frame(m.points, rot, pos)
            cols = _point_colors(m, len(pts))
            if t == LINE_STRIP:
                if len(pts) < 2:
                    continue
                idx = np.repeat(np.arange(len(pts)), 2)[1:-1]
                pts, cols = pts[idx], cols[idx]
            n = len(pts) // 2 * 2
            line_pts.append(pts[:n])
            line_cols.append(cols[:n])
        elif t == ARROW:
            _arrow(m, rot, pos, color, inst)
        elif t == TEXT_VIEW_FACING and m.text:
            labels.append((pos.copy(), str(m.text)))
    dl = DrawList(labels=labels)
    for s in SHAPES:
        if inst[s]:
            dl.instances[s] = np.concatenate(inst[s])
    if line_pts:
        dl.line_points = np.concatenate(line_pts).astype(np.float32)
        dl.line_colors = np.concatenate(line_cols).astype(np.float32)
    return dl


def segments_from_markers(markers, canonical=False):
    """The particles: every LINE_LIST marker's point pairs, in id order, as :class:`Segments`.

    ``canonical`` draws them as the cloud would carry them (:func:`canonical_segments`)."""
    lists = sorted((m for m in markers if int(m.type) == LINE_LIST), key=lambda m: int(m.id))
    parts = []
    for m in lists:
        rot, pos = _pose(m)
        pts = np.asarray(m.points).reshape(-1, 3)
        n = len(pts) // 2 * 2
        if not n:
            continue
        pts = pts[:n] if _is_identity(rot, pos) else _to_frame(pts[:n], rot, pos)
        cols = _point_colors(m, len(pts))[:n]
        if canonical:
            parts.append(canonical_segments(pts, cols))
        else:
            parts.append(Segments(np.ascontiguousarray(pts, np.float32),
                                  np.ascontiguousarray(cols, np.float32)))
    return Segments.concat(parts)


# --- one picture from either particle topic ---------------------------------------------------
#
# particles/segments carries float64 ends and float RGBA; particles/cloud float32 heads, 1 mm
# displacements and 8-bit colours. The viewer draws both at the cloud's precision, so the same
# state gives the same pixels from either topic (at 1 mm and 1/255 nobody sees the
# difference): heads in float32, starts from the quantized displacement (core/quantize.py),
# colours on the 8-bit grid; a tail coloured by the simulator's motion-blur rule (head x
# TAIL_RGB, alpha TAIL_ALPHA) gets that rule applied to the 8-bit head, as the cloud's does.

_TAIL_ALPHA8 = float(np.rint(TAIL_ALPHA * 255.0))


def _from_8bit(c8):
    """8-bit channel values (any numeric dtype) to float32 in [0, 1]."""
    return np.asarray(c8, np.float32) / np.float32(255.0)


def _to_8bit(c):
    return np.rint(np.clip(np.asarray(c, np.float64), 0.0, 1.0) * 255.0)


def _pair_colors(head8, tail8, tail_alpha8, head_alpha8):
    """(2N, 4) float32 colours, tail then head per particle, from 8-bit channels."""
    n = len(head8)
    cols = np.empty((n, 2, 4), np.float32)
    cols[:, 1, :3] = _from_8bit(head8)
    cols[:, 1, 3] = _from_8bit(head_alpha8)
    cols[:, 0, :3] = _from_8bit(tail8)
    cols[:, 0, 3] = _from_8bit(tail_alpha8)
    return cols.reshape(2 * n, 4)


def _tail_rule(head8):
    """The motion-blur tail's 8-bit RGB from the 8-bit head RGB."""
    return np.rint(np.asarray(head8, np.float64) * TAIL_RGB)


def _pair_points(head, disp):
    n = len(head)
    pts = np.empty((n, 2, 3), np.float32)
    pts[:, 1] = head
    pts[:, 0] = starts(head, disp)
    return pts.reshape(2 * n, 3)


def canonical_segments(points, colors):
    """:class:`Segments` for LINE_LIST ``points`` (2N, 3) [m] (float64 as sent) and ``colors``
    (2N, 4), at the cloud's precision (see above)."""
    seg = np.asarray(points, np.float64).reshape(-1, 2, 3)
    cols = np.asarray(colors, np.float32).reshape(-1, 2, 4)
    head, disp, _ = quantize(seg)
    tail_c, head_c = cols[:, 0], cols[:, 1]
    head8 = _to_8bit(head_c[:, :3])
    # Tails that follow the simulator's rule (bit for bit, as core/colors.py makes them).
    rule = (np.all(tail_c[:, :3] == head_c[:, :3] * np.float32(TAIL_RGB), axis=1)
            & (tail_c[:, 3] == np.float32(TAIL_ALPHA)))
    tail8 = np.where(rule[:, None], _tail_rule(head8), _to_8bit(tail_c[:, :3]))
    tail_a8 = np.where(rule, _TAIL_ALPHA8, _to_8bit(tail_c[:, 3]))
    return Segments(_pair_points(head, disp),
                    _pair_colors(head8, tail8, tail_a8, _to_8bit(head_c[:, 3])))


def segments_from_cloud(c):
    """:class:`Segments` from a decoded PointCloud2 (:class:`~particle_sim.wire.cloud.CloudData`)
    read over its field table, the way RViz reads one: ``x, y, z`` (needed), a packed colour
    ``rgb`` or ``rgba`` (bytes B, G, R, A; none: white), ``dx_mm, dy_mm, dz_mm`` (none: zero
    length). ValueError when x, y or z is missing."""
    xyz = [pc2.field(c, k) for k in 'xyz']
    if any(a is None or a.ndim != 1 for a in xyz):
        raise ValueError(f'PointCloud2 needs x, y and z fields, has {", ".join(c.field_order)}')
    n = c.count
    head = np.empty((n, 3), np.float32)
    for k, a in enumerate(xyz):
        head[:, k] = a
    d = [pc2.field(c, f'd{k}_mm') for k in 'xyz']
    disp = np.zeros((n, 3), np.float32)
    if all(a is not None and a.ndim == 1 for a in d):
        for k, a in enumerate(d):
            disp[:, k] = a
    name = 'rgba' if 'rgba' in c.fields else 'rgb'
    v = pc2.field(c, name, as_uint32=True)  # a packed colour, whatever its declared type
    if v is not None and v.ndim == 1:
        head8 = np.stack([(v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF], axis=1)
        alpha8 = (v >> 24) & 0xFF if name == 'rgba' else np.full(n, 255.0)
    else:
        head8, alpha8 = np.full((n, 3), 255.0), np.full(n, 255.0)
    tail_alpha = np.full(n, _TAIL_ALPHA8)
    return Segments(_pair_points(head, disp),
                    _pair_colors(head8, _tail_rule(head8), tail_alpha, alpha8))


class MarkerStore:
    """Markers of one topic keyed by (ns, id), following ADD / DELETE / DELETEALL."""

    def __init__(self):
        self.markers = {}

    def apply(self, markers):
        """Apply one MarkerArray's records in order; returns True when anything changed."""
        changed = False
        for m in markers:
            action = int(m.action)
            if action == DELETEALL:
                changed |= bool(self.markers)
                self.markers.clear()
            elif action == DELETE:
                changed |= self.markers.pop((m.ns, int(m.id)), None) is not None
            else:
                self.markers[(m.ns, int(m.id))] = m
                changed = True
        return changed

    def visible(self, fixed_frame):
        """(records in ``fixed_frame`` or with no frame, sorted names of other frames)."""
        keep, other = [], set()
        for key in sorted(self.markers, key=lambda k: (k[0], k[1])):
            m = self.markers[key]
            if m.frame_id in ('', fixed_frame) or m.frame_id.lstrip('/') == fixed_frame:
                keep.append(m)
            else:
                other.add(m.frame_id)
        return keep, sorted(other)
