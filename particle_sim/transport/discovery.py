"""How far the package's launchers let DDS discovery reach: this machine unless asked. No ROS.

``make demo``, ``demo`` and the launch file start the nodes with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user asks for another range, with the
launcher's own option or by setting the variable: the nodes then announce themselves on this
machine only. It is no access control (a host naming this one in ``ROS_STATIC_PEERS`` still
reaches them; docs/security.md), but it keeps a demo off the network by default.
"""

from typing import Mapping, Optional

VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
RANGES = ('LOCALHOST', 'SUBNET', 'OFF', 'SYSTEM_DEFAULT')
DEFAULT = 'LOCALHOST'


def discovery_range(environ: Mapping[str, str], asked: Optional[str] = None) -> str:
    """The range to start nodes with: ``asked`` (the launcher's option), else the user's
    ``ROS_AUTOMATIC_DISCOVERY_RANGE``, else LOCALHOST. Raises ValueError for an unknown one."""
    for value, where in ((asked, 'discovery range'), (environ.get(VARIABLE), VARIABLE)):
        if value:
            if value.upper() not in RANGES:
                raise ValueError(f"{where} '{value}' is not one of {', '.join(RANGES)}")
            return value.upper()
    return DEFAULT
