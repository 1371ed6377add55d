"""The third-party Python packages the nodes import, and the one line a missing one gets.

:data:`PACKAGES` maps each import name to its pip name and its rosdep key (None where rosdep
has none: those are in requirements-workspace.txt). ``package.xml`` declares every key, and
test/unit/test_dependencies.py holds all three together. A node that finds one missing exits
at start-up with one line naming the package and how to install it, never a traceback:
:func:`require` for what a node needs only in some modes (the viewer's window), and
``particle_sim.nodes.entry`` for whatever a node module imports.
"""

import importlib.util
from typing import Dict, Optional, Tuple

from particle_sim.ros.errors import StartupError

# import name -> (pip distribution, rosdep key or None). Keys from ros/rosdistro
# rosdep/python.yaml; glfw, imgui_bundle, lz4 and backports.zstd have none there.
PACKAGES: Dict[str, Tuple[str, Optional[str]]] = {
    'numpy': ('numpy', 'python3-numpy'),
    'numba': ('numba', 'python3-numba'),
    'OpenGL': ('PyOpenGL', 'python3-opengl'),
    'PIL': ('pillow', 'python3-pil'),
    'yaml': ('PyYAML', 'python3-yaml'),
    'rosbags': ('rosbags', 'python3-rosbags-pip'),
    'ruamel': ('ruamel.yaml', 'python3-ruamel.yaml'),
    'glfw': ('glfw', None),
    'imgui_bundle': ('imgui-bundle', None),
    'lz4': ('lz4', None),
    'backports': ('backports.zstd', None),
}
ROS_PACKAGES = ('rclpy', 'rcl_interfaces', 'ament_index_python', 'launch', 'launch_ros',
                'rosidl_runtime_py', 'rmw')
# What each is for, in the message.
USES = {'PIL': 'PNG frames and screenshots', 'glfw': 'the viewer window',
        'imgui_bundle': "the viewer's controls panel", 'rosbags': 'rosbag2 bags',
        'ruamel': "bag recovery's metadata.yaml", 'lz4': 'lz4-compressed bags',
        'backports': "the MCAP writer's zstd", 'OpenGL': 'the renderer'}


def install_hint(module: str) -> str:
    """How to install the package that provides ``module`` (one clause)."""
    top = module.split('.')[0]
    if top not in PACKAGES:
        return f'pip install {top}'
    pip, key = PACKAGES[top]
    if key is None:
        return (f'pip install {pip} (in a ROS workspace: pip install -r '
                'src/particle_sim/requirements-workspace.txt)')
    return f'rosdep install --from-paths src --ignore-src -y (rosdep key {key}), ' \
        f'or pip install {pip}'


def is_ros(top: str) -> bool:
    """A ROS 2 package (rclpy, the message packages ...), which comes with a ROS install."""
    return top in ROS_PACKAGES or top.endswith(('_msgs', '_srvs', '_interfaces'))


def missing_line(module: str) -> str:
    """The one line for a missing ``module`` (after ``prog: error: ``)."""
    top = module.split('.')[0]
    if is_ros(top):
        return (f"the ROS 2 package '{top}' cannot be imported (import {module}); source "
                'your ROS 2 install (source /opt/ros/<distro>/setup.bash) or, without one, '
                'pip install -r requirements-jazzy.txt')
    pip = PACKAGES.get(top, (top, None))[0]
    use = f', for {USES[top]}' if top in USES else ''
    return f"the Python package '{pip}' is not installed (import {top}{use}); install it " \
        f'with: {install_hint(top)}'


def missing(*modules: str) -> Optional[str]:
    """The first of ``modules`` that cannot be imported, or None."""
    for m in modules:
        try:
            if importlib.util.find_spec(m) is None:
                return m
        except (ImportError, ValueError):  # a parent package is missing
            return m
    return None


def require(*modules: str) -> None:
    """Raise :class:`StartupError` (one line, exit 2) when one of ``modules`` is missing."""
    m = missing(*modules)
    if m is not None:
        raise StartupError(missing_line(m))
