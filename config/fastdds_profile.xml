<?xml version="1.0" encoding="UTF-8"?>
<!--
  particle_sim's Fast DDS profile, applied by every executable (particle_sim/dds.py) unless
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE is already set.

  Why: a 100k-particle frame is 8 MB. With the default transports (SHM with 512 kB segments
  plus UDPv4) Fast DDS 2.14 falls back to fragmenting such samples, and reliable 8 MB frames
  crawl at under 20 Hz with most frames lost. One 64 MB shared-memory segment holds several
  whole frames, so same-host traffic is one copy per frame. UDPv4 stays listed so discovery and
  cross-host traffic keep working. See docs/PERFORMANCE.md for the measurements.
-->
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>particle_sim_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>  <!-- 64 MB: several 8-24 MB frames in flight -->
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
