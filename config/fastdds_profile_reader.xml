<?xml version="1.0" encoding="UTF-8"?>
<!--
  particle_sim's Fast DDS profile for nodes that receive big frames but send only small
  messages (viewer, recorder): fastdds_profile.xml with a 4 MB shared-memory segment instead of
  64 MB. A sender's segment holds what it sends, so these nodes still get 8 MB frames through
  shared memory, without a 64 MB segment of their own. test/test_sim_dds_profile.py keeps the
  three profiles in step.
-->
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>particle_sim_shm</transport_id>
      <type>SHM</type>
      <segment_size>4194304</segment_size>  <!-- 4 MB: this node only sends small messages -->
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>particle_sim_udp</transport_id>
      <type>UDPv4</type>
      <!-- A 2.2 MB cloud frame arrives from the network as 34 datagrams of 64 kB at link
           speed; the kernel's default 208 kB overflows and frames are lost. The kernel caps
           this at net.core.rmem_max: raise that to 4194304 on receiving hosts
           (docs/distributed.md). -->
      <receiveBufferSize>4194304</receiveBufferSize>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="particle_sim_participant" is_default_profile="true">
    <rtps>
      <!-- Only the transports above: the builtin SHM has 512 kB segments. -->
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>particle_sim_shm</transport_id>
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
