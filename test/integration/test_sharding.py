"""Sharded simulators, started exactly as ``demo --shards 2`` starts them.

Each shard is a ``simulator`` in ``/shard<i>`` with seed 1000+i and ``particle_count / 2``; the
viewer draws the union of the shard topics. Checked: the union carries twice the particles of
one shard (points received, and lit pixels in the headless viewer's frames), the seeds differ,
and no particle position of one shard turns up in the other, while a twin started with shard
0's seed does reproduce shard 0's positions (so the position check can tell seeds apart).
"""

import os
import time

import numpy as np
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from conftest import BIN
from fixtures.viewer_probe import has_no_data_caption, load, pngs
from particle_sim.nodes import demo
from particle_sim.wire.markers import decode_marker_array

TOTAL = 1000  # particles over both shards
STEP_RATE = 60.0
# Short lives keep every particle near the emitter, in view: lit pixels then follow the count.
LIFETIME = ['-p', 'lifetime_range:=[15, 45]']


def shard_commands(out_dir):
    args = demo.parse_args(['--shards', '2', '--particle-count', str(TOTAL), '--headless',
                            'true', '--duration', '0', '--out', out_dir], {})
    cmds = dict(demo.node_commands(args, BIN))
    extra = ['-p', f'step_rate:={STEP_RATE}', '-p', 'backend:=numpy', *LIFETIME]
    viewer = cmds['viewer'] + ['-p', 'show_grid:=false', '-p', 'frame_interval:=0.4',
                               '-p', 'width:=480', '-p', 'height:=360',
                               '-r', 'scene/markers:=/sharding_test/no_scene']
    return cmds['simulator0'] + extra, cmds['simulator1'] + extra, viewer, args.frames


class Frames:
    """Every segments frame received on one topic, decoded to (points (2N, 3), time)."""

    def __init__(self, ros, topic):
        self.topic, self.items = topic, []
        ros.node.create_subscription(
            MarkerArray, topic, self.on_msg,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE), raw=True)

    def on_msg(self, buf):
        pts = np.concatenate([m.points for m in decode_marker_array(buf)])
        self.items.append((pts.copy(), time.monotonic()))

    def moving_heads(self, since=0.0):
        """Set of head positions (bytes) of particles that moved in their last step."""
        out = set()
        for pts, t in self.items:
            if t < since:
                continue
            tail, head = pts[0::2], pts[1::2]
            moved = np.any(tail != head, axis=1)  # a respawned particle sits on the emitter
            out.update(map(bytes, np.ascontiguousarray(head[moved])))
        return out


def get_param(ros, node, name):
    cli = ros.node.create_client(GetParameters, f'{node}/get_parameters')
    ros.spin_until(cli.service_is_ready, 15, f'{node}/get_parameters')
    fut = cli.call_async(GetParameters.Request(names=[name]))
    ros.spin_until(fut.done, 10, f'{name} of {node}')
    return parameter_value_to_python(fut.result().values[0])


def lit(img):
    """Pixels that are not the viewer's background colour (the grid and scene are off)."""
    return int(np.count_nonzero(np.any(img != img[-1, -1], axis=2)))


def viewer_lit(frames_dir, after, k, ros, what):
    """Mean lit pixels of the first ``k`` viewer frames with particles written after ``after``.

    ``after`` is a wall-clock time (PNG modification times).
    """
    seen = {}

    def drawn():
        for p in pngs(frames_dir):
            if p not in seen and os.path.getmtime(p) > after:
                img = load(p)
                seen[p] = lit(img) if not has_no_data_caption(img) else 0
        return [v for v in seen.values() if v > 0][:k]

    ros.spin_until(lambda: len(drawn()) >= k, 20, what)
    return float(np.mean(drawn()))


def test_two_shards_render_twice_the_particles_of_one_with_distinct_seeds(ros, tmp_path):
    sim0, sim1, viewer, frames_dir = shard_commands(str(tmp_path))
    twin = [a.replace('/shard0', '/twin') for a in sim0]  # shard 0's seed, its own namespace
    f0 = Frames(ros, '/shard0/particles/segments')
    f1 = Frames(ros, '/shard1/particles/segments')
    ft = Frames(ros, '/twin/particles/segments')
    os.makedirs(frames_dir, exist_ok=True)
    ros.start(sim0[0], *sim0[1:])
    ros.start(twin[0], *twin[1:])
    ros.start(viewer[0], *viewer[1:])
    ros.spin_until(lambda: f0.items and ft.items, 30, 'segments from shard 0 and its twin')

    # One shard: TOTAL / 2 particles, on the topics and in the viewer.
    n = TOTAL // 2
    assert len(f0.items[-1][0]) == 2 * n
    one_lit = viewer_lit(frames_dir, time.time() + 1.5, 3, ros, 'viewer frames of one shard')

    ros.start(sim1[0], *sim1[1:])
    ros.spin_until(lambda: f1.items, 30, 'segments from shard 1')
    union = len(f0.items[-1][0]) + len(f1.items[-1][0])
    assert union == 2 * len(f0.items[-1][0]) == 2 * TOTAL
    two_lit = viewer_lit(frames_dir, time.time() + 1.5, 3, ros, 'viewer frames of two shards')
    print(f'\nlit pixels: one shard {one_lit:.0f}, two shards {two_lit:.0f} '
          f'({two_lit / one_lit:.2f}x)')
    # Twice the segments; overlapping lines make the pixel ratio somewhat less than 2.
    assert 1.4 < two_lit / one_lit < 2.6

    # Seeds: 1000 + i, and no shared trajectories.
    assert get_param(ros, '/shard0/simulator', 'seed') == 1000
    assert get_param(ros, '/shard1/simulator', 'seed') == 1001
    assert get_param(ros, '/shard1/simulator', 'particle_count') == n
    since = time.monotonic()
    ros.spin_for(2.0)
    h0, h1, ht = f0.moving_heads(since), f1.moving_heads(since), ft.moving_heads(since)
    assert len(h0) > 10 * n and len(h1) > 10 * n
    assert not h0 & h1, f'{len(h0 & h1)} positions shared by shards 0 and 1'
    assert len(h0 & ht) > n, 'a twin with the same seed should retrace shard 0'
