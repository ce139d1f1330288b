<?xml version="1.0" encoding="UTF-8" ?>
<!--
  pendulum3d_ros: Fast DDS on this host only (loaded through FASTRTPS_DEFAULT_PROFILES_FILE by
  pendulum3d_ros.ros.environment, with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT so that
  rmw_fastrtps leaves the participant as this profile makes it).
  Shared memory and UDPv4 on 127.0.0.1 only; discovery by unicast to the participant ports
  of 127.0.0.1 (no multicast), as rmw_fastrtps does for LOCALHOST, with room for 32
  participants (processes) per domain. The nodes announce only UDPv4 127.0.0.1 for their data
  (defaultUnicastLocatorList), so data between them travels over loopback UDP: without that
  list it went over shared memory, 4-6 points more steps on time in real time, but a reader
  stopped for a few seconds lost more (a port queue of 512 against a socket buffer), and with
  a larger port queue it never received again, silently (README, Speed).
  The history memory policies, the publish mode and data sharing below are what rmw_fastrtps
  sets itself unless RMW_FASTRTPS_USE_QOS_FROM_XML=1, which only the recorder's process sets
  (environment.free_reader_memory): for it they are the rmw's own (synchronous publishing
  since Iron, data sharing off, builtin histories reallocating) but for its readers, DYNAMIC.
  Writers send a heartbeat every 0.1 s (Fast DDS: 3 s): a reader that missed a datagram (its
  socket overflowed while it was starved) learns of it and has it resent within 0.1 s, while
  the sample is still in the writer's history (ros/qos.py HISTORY).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pendulum3d_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pendulum3d_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pendulum3d_loopback" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>pendulum3d_shm</transport_id>
        <transport_id>pendulum3d_loopback_udp</transport_id>
      </userTransports>
      <builtin>
        <readerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</readerHistoryMemoryPolicy>
        <writerHistoryMemoryPolicy>PREALLOCATED_WITH_REALLOC</writerHistoryMemoryPolicy>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
  <data_reader profile_name="pendulum3d_reader" is_default_profile="true">
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
  <data_writer profile_name="pendulum3d_writer" is_default_profile="true">
    <qos>
      <publishMode><kind>SYNCHRONOUS</kind></publishMode>
      <data_sharing><kind>OFF</kind></data_sharing>
    </qos>
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
</profiles>
