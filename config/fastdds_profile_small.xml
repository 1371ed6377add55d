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
</profiles>
