"""The package's topics and the message type its nodes publish on each: the one table.

The recorder takes the type it expects on a topic from here (docs/bag.md, "Which type is
recorded"); a new topic is one line. Relative names are resolved in the publishing node's
namespace, so ``particles/segments`` also covers a shard's ``/shard0/particles/segments``.
README's Topics table lists the same. No ROS imports here.
"""

from typing import Dict, Optional

TYPES: Dict[str, str] = {
    'particles/segments': 'visualization_msgs/msg/MarkerArray',
    'particles/cloud': 'sensor_msgs/msg/PointCloud2',
    'scene/markers': 'visualization_msgs/msg/MarkerArray',
    'curve/markers': 'visualization_msgs/msg/MarkerArray',
    'setpoints/emitter': 'geometry_msgs/msg/PointStamped',
    'setpoints/attractor': 'geometry_msgs/msg/PointStamped',
    'setpoints/mass': 'std_msgs/msg/Float64',
    'setpoints/ejection': 'geometry_msgs/msg/Vector3Stamped',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def expected_type(topic: str) -> Optional[str]:
    """The type the package's nodes publish on ``topic`` (a resolved, absolute name), or None.

    An absolute table name matches itself; a relative one matches in any namespace.
    """
    for name, msgtype in TYPES.items():
        if topic == name if name.startswith('/') else \
                (topic == '/' + name or topic.endswith('/' + name)):
            return msgtype
    return None
