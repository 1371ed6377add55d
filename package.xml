<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>particle_sim</name>
  <version>0.1.0</version>
  <description>
    A particle system over DDS: a simulator (attractor, drag with wind, spherical obstacles,
    lifetimes), a Bezier curve animator for the emitter, attractor and mass, and a PyOpenGL viewer.
  </description>
  <maintainer email="particle-sim@example.com">particle_sim developers</maintainer>
  <license>Apache-2.0</license>

  <!-- rosdep keys: ros/rosdistro rosdep/python.yaml and the jazzy / kilted distribution.yaml.
       What rosdep has no key for (glfw, imgui-bundle, lz4, backports.zstd) is in
       requirements-workspace.txt; test/unit/test_dependencies.py checks both against every
       import of the package. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- the launch file, and the `ros2 launch` command -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- optional at run time: the parallel physics kernel (numpy is the fallback) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-opengl</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- a pip key: on Ubuntu 24.04 rosdep needs PIP_BREAK_SYSTEM_PACKAGES=1 to install it -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>builtin_interfaces</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
