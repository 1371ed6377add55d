"""Launch the particle system: ``ros2 launch particle_sim particles_launch.py``.

Arguments (``ros2 launch particle_sim particles_launch.py --show-args``): ``curve_file``,
``particle_count``, ``headless`` (default ``auto``: headless without a display), ``use_viewer``,
``shards`` and ``discovery_range``. The nodes discover each other on this machine only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless ``discovery_range:=SUBNET`` or the variable
in the environment asks for more (docs/distributed.md). Every node reads ``config/params.yaml``;
with ``shards:=N`` the simulators run in ``/shard0`` ... ``/shardN-1``, share the global
setpoints by remapping, and the viewer draws the union of their segments. Which nodes start,
with which names, namespaces, parameters and remappings, is decided by
``particle_sim.ros.launch_plan`` (also used by ``demo``); this file only turns that plan into
``launch_ros`` actions. A bad argument stops the launch with one line per bad value, e.g.
``shards:=0: must be a whole number from 1 to 64``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from particle_sim.ros import launch_plan


def _nodes(context, params_file):
    values = {name: LaunchConfiguration(name).perform(context)
              for name, _, _ in launch_plan.ARGUMENTS}
    options = launch_plan.parse(values)  # LaunchArgumentError: launch prints it, exits 1
    env = launch_plan.environment(options, os.environ)
    return [Node(package='particle_sim', executable=n.executable, name=n.name,
                 namespace=n.namespace, parameters=[params_file, n.parameters],
                 remappings=list(n.remappings), additional_env=env, output='screen')
            for n in launch_plan.plan(options, os.environ)]


def generate_launch_description():
    share = get_package_share_directory('particle_sim')
    params_file = os.path.join(share, 'config', 'params.yaml')
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in launch_plan.ARGUMENTS]
        + [OpaqueFunction(function=_nodes, args=[params_file])])
