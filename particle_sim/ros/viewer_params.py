"""The viewer node's parameter table, and which parameters are live view settings.

The panel offers the choices written here (``render_mode``, through
:func:`~particle_sim.ros.spec.choices`).
"""

from typing import List, Optional, Tuple

from particle_sim.ros.spec import Spec
from particle_sim.viewer.render.colors import parse_color
from particle_sim.wire.reports import shorten


def check_background(text: str) -> Optional[str]:
    """A colour :func:`~particle_sim.viewer.render.colors.parse_color` reads; a reason or None
    (the value quoted cut short)."""
    try:
        parse_color(text)
    except ValueError as e:
        return f'background: {str(e).replace(text, shorten(text, 40))}'
    return None


def check_max_fps(fps: float) -> Optional[str]:
    """0 (uncapped) or at least 1 Hz."""
    if 0 < fps < 1:
        return (f'max_fps must be 0 (uncapped) or at least 1, got {fps}: the window reads the '
                'mouse and keys once a frame')
    return None


DEFAULT_CLOUD_TOPICS: List[str] = ['particles/cloud']
S = Spec
SPECS: Tuple[Spec, ...] = (
    S('headless', bool, False, 'Render offscreen with EGL (no display) and write PNG frames.',
      read_only=True),
    S('width', int, 1280, 'Image width (the initial window width).', lo=16, hi=8192,
      units='px'),
    S('height', int, 720, 'Image height (the initial window height).', lo=16, hi=8192,
      units='px'),
    S('render_mode', str, 'lines', 'How particles are drawn: motion-blurred segments or '
      'round view-facing billboards at the segment heads.', choices=('lines', 'billboards')),
    S('show_constraints', bool, True, 'Draw the curve inputs, control points and curves.'),
    S('blending', bool, True, 'Blend particles (alpha for lines, additive for billboards).'),
    S('point_size', float, 5.0, 'Billboard diameter at the orbit distance (perspective '
      'scaled).', lo=1.0, hi=64.0, units='px'),
    S('background', str, '#0b0f17', "Background colour, '#rrggbb' or 'r,g,b'.",
      rule=check_background, constraints="'#rrggbb', or 'r,g,b' in 0-1 or 0-255."),
    S('show_grid', bool, True, 'Draw the ground grid on z = 0.'),
    S('fixed_frame', str, 'map', 'The one frame markers are drawn in; others are skipped.',
      read_only=True),
    S('output_dir', str, 'out/viewer', 'Where PNG frames and screenshots are written (created '
      'if missing); a change must stay inside output_roots.'),
    S('output_roots', 'string[]', ['.'], 'Folders output_dir may name at run time (relative '
      'ones from the working directory); the output_dir given at start-up is always allowed. '
      'Only the local operator sets them, at start-up.', read_only=True),
    S('frame_interval', float, 1.0, 'Seconds between PNG frames (headless, or record_window).',
      lo=0.0, hi=3600.0, positive=True, units='s'),
    S('duration', float, 0.0, 'Quit after this many seconds; 0 runs until stopped.', lo=0.0,
      hi=1e9, units='s'),
    S('max_fps', float, 60.0, 'Window frame-rate cap, 0 or 1..1000; 0 draws as fast as '
      'possible.', lo=0.0, hi=1000.0, units='Hz', rule=check_max_fps,
      constraints='0 (uncapped), or 1 to 1000.'),
    S('record_window', bool, False, 'Also write the window (with its panel) to output_dir '
      'every frame_interval.'),
    S('show_panel', bool, True, 'Show the controls panel in the window.'),
    S('simulator_node', str, 'simulator', 'Node whose parameters the panel sets.',
      read_only=True, name_kind='node_path'),
    S('animator_node', str, 'curve_animator', 'The curve animator the panel controls.',
      read_only=True, name_kind='node_path'),
    S('cloud_topics', 'string[]', DEFAULT_CLOUD_TOPICS, 'PointCloud2 particle topics drawn '
      'together (one per simulator shard).', read_only=True, name_kind='topic'),
    S('segment_topics', 'string[]', [], 'MarkerArray (LINE_LIST) particle topics drawn with '
      'the clouds; given while cloud_topics keeps its default, they are drawn instead of it.',
      read_only=True, name_kind='topic'),
)
# Parameters that are fields of viewer.app.Settings, applied live.
SETTINGS: Tuple[str, ...] = (
    'headless', 'width', 'height', 'render_mode', 'show_constraints', 'blending', 'point_size',
    'background', 'show_grid', 'output_dir', 'frame_interval', 'duration', 'max_fps',
    'record_window', 'show_panel')


def particle_topics(cloud_topics: List[str], segment_topics: List[str]) -> Tuple[List[str],
                                                                              List[str]]:
    """(cloud topics, segment topics) the viewer subscribes to: segment topics alone replace
    the default cloud topic (a user who names the segments wants those, not both)."""
    clouds = list(cloud_topics)
    if segment_topics and clouds == DEFAULT_CLOUD_TOPICS:
        clouds = []
    return clouds, list(segment_topics)
