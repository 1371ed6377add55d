"""Encode/decode speed of the numpy MarkerArray codec against rclpy, side by side in one run.

``python -m benchmarks.codec [--segments 100000]`` (``--smoke``: 1000 segments, 3 repeats)
prints the median time of:

- encode: :func:`markers.encode_segments` vs building the rclpy ``Marker`` (Points and
  ColorRGBAs) and ``serialize_message``;
- decode: :func:`markers.decode_marker_array` (plus touching the arrays) vs
  ``deserialize_message``.
"""

import argparse
import statistics

import numpy as np

from benchmarks.common import add_smoke, times_ms


def _median_ms(fn, repeat):
    return statistics.median(times_ms(fn, repeat))


def run(n, repeat=15, ros_repeat=3):
    """Median times [ms] for n segments; returns a dict of figures."""
    from geometry_msgs.msg import Point
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from particle_sim.core.colors import segment_colors
    from particle_sim.wire.markers import decode_marker_array, encode_segments

    rng = np.random.default_rng(0)
    seg = rng.uniform(-5, 5, (n, 2, 3))
    age = rng.integers(0, 400, n)
    col = segment_colors('age', n, age=age, life=480 - age)

    def ours():
        return encode_segments(seg, col, 'map', (1, 2), 'segments', 0.02)

    def theirs():
        m = Marker(ns='segments', type=Marker.LINE_LIST)
        m.header.frame_id = 'map'
        m.scale.x = 0.02
        m.pose.orientation.w = 1.0
        m.points = [Point(x=x, y=y, z=z) for x, y, z in seg.reshape(-1, 3).tolist()]
        m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in col.reshape(-1, 4).tolist()]
        return serialize_message(MarkerArray(markers=[m]))

    buf = ours()
    enc = _median_ms(ours, repeat)
    enc_colors = _median_ms(lambda: segment_colors('age', n, out=col, age=age,
                                                   life=480 - age), repeat)
    enc_ros = _median_ms(theirs, ros_repeat)

    def dec():
        m = decode_marker_array(buf)[0]
        return float(m.points[-1, 2]) + float(m.colors[-1, 3])  # touch the data

    dec_ours = _median_ms(dec, repeat * 10)
    dec_ros = _median_ms(lambda: deserialize_message(buf, MarkerArray), ros_repeat)

    def dec_copy():
        m = decode_marker_array(buf)[0]
        return m.points.copy(), m.colors.copy()  # what a consumer that keeps the data pays

    dec_copy_ms = _median_ms(dec_copy, repeat)
    return dict(segments=n, bytes=len(buf), encode_ms=enc, colors_ms=enc_colors,
                encode_rclpy_ms=enc_ros, encode_speedup=enc_ros / enc, decode_ms=dec_ours,
                decode_copy_ms=dec_copy_ms, decode_rclpy_ms=dec_ros,
                decode_speedup=dec_ros / dec_ours, decode_copy_speedup=dec_ros / dec_copy_ms)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--segments', type=int, nargs='+', default=[1000, 100_000, 300_000])
    ap.add_argument('--repeat', type=int, default=15, help='timed runs of the numpy codec')
    ap.add_argument('--ros-repeat', type=int, default=3, help='timed runs of rclpy')
    add_smoke(ap, argv, segments=[1000], repeat=3, ros_repeat=1)
    args = ap.parse_args(argv)
    for n in args.segments:
        r = run(n, args.repeat, args.ros_repeat)
        print(f"{n:8d} segments ({r['bytes'] / 1e6:5.2f} MB): "
              f"encode {r['encode_ms']:7.3f} ms (colours {r['colors_ms']:6.3f} ms) vs rclpy "
              f"{r['encode_rclpy_ms']:8.1f} ms = {r['encode_speedup']:6.0f}x | decode "
              f"{r['decode_ms']:7.4f} ms view / {r['decode_copy_ms']:6.3f} ms copied vs rclpy "
              f"{r['decode_rclpy_ms']:8.1f} ms = {r['decode_speedup']:7.0f}x / "
              f"{r['decode_copy_speedup']:5.0f}x", flush=True)


if __name__ == '__main__':
    main()
