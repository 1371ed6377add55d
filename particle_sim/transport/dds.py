"""The package's Fast DDS profile: shared memory with large segments, so 8 MB frames pass.

Every executable calls :func:`apply_fastdds_profile` before ``rclpy.init`` so that the
participant it creates reads the profile. A profile the user already set is left alone.
"""

import os

from particle_sim.transport.distro import PROFILE_VARIABLE, profile_variables

# Both names: Fast DDS 2.x (Jazzy) reads the first, 3.x (Kilted) the second. A profile the
# user set in either is kept; ours goes in the one this distro's Fast DDS reads.
PROFILE_ENV_VARS = tuple(PROFILE_VARIABLE.values())
# One profile per role; all list UDPv4, so every node talks to every other.
PROFILES = {
    'large': 'fastdds_profile.xml',  # sends big frames: a 64 MB shared-memory segment
    'reader': 'fastdds_profile_reader.xml',  # receives them: a 4 MB segment of its own
    'udp': 'fastdds_profile_small.xml',  # neither: UDPv4 only, maps no segment
}


def share_dir():
    """The installed ``share/particle_sim`` folder, or the source tree's root when not installed.

    Both hold ``config/``, so ``os.path.join(share_dir(), 'config', ...)`` works either way.
    """
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if os.path.isfile(os.path.join(here, 'package.xml')):
        return here  # editable install or source checkout
    try:
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory('particle_sim')
    except Exception:  # noqa: BLE001 - any lookup failure means "not installed"
        return here


def config_path(*parts):
    """Path of a file under the package's ``config/`` folder."""
    return os.path.join(share_dir(), 'config', *parts)


def profile_path(role='large'):
    """Path of the shipped Fast DDS XML profile for a node's ``role`` (see PROFILES)."""
    return config_path(PROFILES[role])


def apply_fastdds_profile(environ=None, role='large'):
    """Point the Fast DDS profile variable at the shipped file, unless one is already set.

    Sets exactly the variable this distro's Fast DDS reads (both when the distro is unknown:
    setting the 2.x name on 3.x only adds a deprecation line to every node's output).
    Returns the profile path in effect, or None when the user's own setting was kept.
    Works on ``os.environ`` by default, or on a dict (for child-process environments).
    """
    env = os.environ if environ is None else environ
    if any(env.get(name) for name in PROFILE_ENV_VARS):
        return None
    path = profile_path(role)
    if not os.path.isfile(path):
        return None
    for name in profile_variables(env):
        env[name] = path
    return path
