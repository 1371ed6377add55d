"""The ``curve/markers`` MarkerArray: input points, control points and the sampled curve.

Per 3-D position channel (emitter, attractor) there are three markers, each ``id`` 0:

- ns ``<channel>/inputs``: SPHERE_LIST at the n input positions (0.12 m spheres);
- ns ``<channel>/controls``: SPHERE_LIST at the 4 control points of every segment, in
  segment order, 4n points (0.06 m spheres, a lighter colour);
- ns ``<channel>/curve``: LINE_STRIP along the closed curve, 32 samples per segment plus the
  first point again (0.02 m wide).

The array starts with a DELETEALL marker, so a republished array replaces the old one whole.
With ``show_constraints`` off only the curves are sent.
"""

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from curve_animator import bezier

POSITION_CHANNELS = ('emitter', 'attractor')
SAMPLES_PER_SEGMENT = 32
INPUT_SIZE, CONTROL_SIZE, LINE_WIDTH = 0.12, 0.06, 0.02  # [m]
# channel -> (inputs, controls, curve) colours as RGBA
COLOURS = {
    'emitter': ((1.0, 0.55, 0.1, 1.0), (1.0, 0.9, 0.35, 1.0), (1.0, 0.55, 0.1, 0.8)),
    'attractor': ((0.2, 0.5, 1.0, 1.0), (0.45, 0.9, 1.0, 1.0), (0.2, 0.5, 1.0, 0.8)),
}


def _marker(ns, kind, size, colour, points, frame_id, stamp):
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = ns, 0, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = size
    m.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=colour[3])
    m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in points]
    return m


def build(channels, frame_id, stamp, show_constraints=True):
    """The MarkerArray for ``channels`` (name -> values (n, width)); ``stamp`` a Time msg."""
    clear = Marker()
    clear.header.frame_id, clear.header.stamp = frame_id, stamp
    clear.action = Marker.DELETEALL
    out = [clear]
    for name in POSITION_CHANNELS:
        if name not in channels:
            continue
        inputs, controls, line = bezier.drawing(channels[name], SAMPLES_PER_SEGMENT)
        c_in, c_ctrl, c_line = COLOURS[name]
        if show_constraints:
            out.append(_marker(f'{name}/inputs', Marker.SPHERE_LIST, INPUT_SIZE, c_in,
                               inputs, frame_id, stamp))
            out.append(_marker(f'{name}/controls', Marker.SPHERE_LIST, CONTROL_SIZE, c_ctrl,
                               controls.reshape(-1, 3), frame_id, stamp))
        out.append(_marker(f'{name}/curve', Marker.LINE_STRIP, LINE_WIDTH, c_line, line,
                           frame_id, stamp))
    return MarkerArray(markers=out)
