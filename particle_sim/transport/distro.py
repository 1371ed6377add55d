"""Which ROS 2 distribution, and which Fast DDS major version, this process runs with.

No ROS imports: nothing here starts rclpy. A sourced ROS install sets ``ROS_DISTRO``; the PyPI
wheels do not, so the installed rclpy's version tells instead (its metadata is present in both
kinds of install). The direct rcl publish (raw_publish.py) is only used on the distributions it
was written for, and the Fast DDS profile goes in the one variable that distro's Fast DDS reads.
"""

import glob
import importlib.metadata
import os
import sys
from typing import Mapping, Optional, Tuple

# rclpy's major version on each distribution (Jazzy 7.1.x, Kilted 9.x).
RCLPY_MAJOR = {7: 'jazzy', 9: 'kilted'}
# Fast DDS major version of each distribution (Jazzy: fastrtps 2.14, Kilted: fastdds 3.2).
FASTDDS_MAJOR = {'jazzy': 2, 'kilted': 3}
# The profile variable each Fast DDS major reads: 2.x reads only the first, 3.x the second
# (and rmw_fastrtps 9 logs a deprecation line when the first is set).
PROFILE_VARIABLE = {2: 'FASTRTPS_DEFAULT_PROFILES_FILE', 3: 'FASTDDS_DEFAULT_PROFILES_FILE'}


def rclpy_version() -> Optional[str]:
    """The installed rclpy's version ('7.1.5'), or None when there is none."""
    try:
        return importlib.metadata.version('rclpy')
    except importlib.metadata.PackageNotFoundError:
        return None


def ros_distro(environ: Optional[Mapping[str, str]] = None) -> Optional[str]:
    """'jazzy', 'kilted', another name from ``ROS_DISTRO``, or None when unknown.

    ``ROS_DISTRO`` wins when set (a sourced install, or ``make test ROS_DISTRO=kilted``);
    otherwise the rclpy major version names it.
    """
    env = os.environ if environ is None else environ
    name = env.get('ROS_DISTRO', '').strip().lower()
    if name:
        return name
    version = rclpy_version()
    if version is None:
        return None
    try:
        return RCLPY_MAJOR.get(int(version.split('.')[0]))
    except ValueError:
        return None


def _library_major(environ: Mapping[str, str]) -> Optional[int]:
    """3 or 2 from the Fast DDS library on LD_LIBRARY_PATH or in this prefix, or None."""
    dirs = [d for d in environ.get('LD_LIBRARY_PATH', '').split(os.pathsep) if d]
    for d in dirs + [os.path.join(sys.prefix, 'lib')]:
        if glob.glob(os.path.join(d, 'libfastdds.so.3*')):
            return 3
        if glob.glob(os.path.join(d, 'libfastrtps.so.2*')):
            return 2
    return None


def fastdds_major(environ: Optional[Mapping[str, str]] = None) -> Optional[int]:
    """2 (Jazzy), 3 (Kilted), the library's major on another distro, or None."""
    env = os.environ if environ is None else environ
    major = FASTDDS_MAJOR.get(ros_distro(env) or '')
    return major if major is not None else _library_major(env)


def profile_variables(environ: Optional[Mapping[str, str]] = None) -> Tuple[str, ...]:
    """The profile variable(s) to set: the one this Fast DDS reads, or both when unknown."""
    major = fastdds_major(environ)
    if major in PROFILE_VARIABLE:
        return (PROFILE_VARIABLE[major],)
    return tuple(PROFILE_VARIABLE.values())
