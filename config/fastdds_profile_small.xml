<?xml version="1.0" encoding="UTF-8"?>
<!--
  particle_sim's Fast DDS profile for the curve_animator, which neither sends nor receives big
  frames: UDPv4 only, with fastdds_profile.xml's QoS. With no shared-memory transport it maps
  no other participant's 64 MB segment (over shared memory, every local participant reads the
  simulator's discovery packets out of that segment and so, page by page, maps all of it).
  Every other node lists UDPv4 too, so they all talk to it. Note: with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps adds a shared-memory transport itself.
  test/test_sim_dds_profile.py keeps the QoS of the three profiles in step.
-->
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>particle_sim_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="particle_sim_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>particle_sim_udp</transport_id>
      </userTransports>
    </rtps>
  </participant>

  <!-- Reuse sample memory, growing it only when a bigger frame comes along. -->
  <data_writer profile_name="particle_sim_writer" is_default_profile="true">
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
  <data_reader profile_name="particle_sim_reader" is_default_profile="true">
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_reader>
  <!-- Every service's reply writer (rmw_fastrtps reads the profile named "service"). Before it
       answers, a service waits up to max_blocking_time for the client's reply reader to be
       discovered, then drops the answer (rclpy: "failed to send response (timeout)") and the
       client, `ros2 param set` too, waits forever. Fast DDS's default is 100 ms; a reader
       announcement that is lost, or read late on a busy machine, is repaired about 1 s later
       (test_multihost.py drops one: the answer comes after 1 s). The wait ends as soon as the
       reader is matched and holds the node's Python threads meanwhile (rclpy keeps the GIL). -->
  <data_writer profile_name="service">
    <qos>
      <reliability>
        <max_blocking_time>
          <sec>3</sec>
          <nanosec>0</nanosec>
        </max_blocking_time>
      </reliability>
    </qos>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
</profiles>
