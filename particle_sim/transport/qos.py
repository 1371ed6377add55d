"""Every QoS profile of the package, in one place (README's Topics table lists them by topic).

Nodes, the bag tools and the benchmarks all take their profiles from here.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_parameter_events,
)

DEFAULT_DEPTH = 10  # ROS's default keep-last depth


def keep_last(depth: int, reliable: bool = True, latched: bool = False) -> QoSProfile:
    """Keep-last ``depth``; reliable or best effort; transient-local (latched) or volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# particles/segments: reliable, only the newest frame queued, nothing kept for late joiners.
SEGMENTS = keep_last(1)
# particles/cloud, as the simulator offers it: the same. Reliable readers (the recorder) and
# best-effort ones (`ros2 topic hz`, sensor-data QoS) both match.
CLOUD = keep_last(1)
# particles/cloud, as the viewer takes it: best effort, so no frame is ever repaired or waited
# for (a reliable reader delivers in order: one lost fragment holds the newer frames back
# until the writer's next heartbeat, up to 3 s, and after a stall it first takes what it
# missed) and no NACK makes the writer send fragments twice; two frames of room so one
# arriving while the last is taken is kept (docs/distributed.md, docs/PERFORMANCE.md).
CLOUD_READER = keep_last(2, reliable=False)
# scene/markers and curve/markers: the last array stays for subscribers that join later.
LATCHED = keep_last(1, latched=True)
# setpoints/*: reliable with a short queue; the simulator only uses the latest.
SETPOINTS = keep_last(DEFAULT_DEPTH)
# /diagnostics, and a played topic whose bag recorded no QoS: ROS's default profile.
DEFAULT = keep_last(DEFAULT_DEPTH)
DIAGNOSTICS = DEFAULT
# /parameter_events, as every rclpy node publishes it (the viewer panel follows it).
PARAMETER_EVENTS = qos_profile_parameter_events
