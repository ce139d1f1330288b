<?xml version="1.0" encoding="UTF-8" ?>
<!--
  pendulum3d_ros: Fast DDS on this host only (loaded through FASTRTPS_DEFAULT_PROFILES_FILE by
  pendulum3d_ros.ros.environment, with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT so that
  rmw_fastrtps leaves the participant as this profile makes it).
  Shared memory first, then UDPv4 on 127.0.0.1 only; discovery by unicast to the participant
  ports of 127.0.0.1 (no multicast), as rmw_fastrtps does for LOCALHOST, with room for 32
  participants (processes) per domain.
  The reader and writer profiles below take effect only in a process that sets
  RMW_FASTRTPS_USE_QOS_FROM_XML=1 (the recorder: environment.free_reader_memory): readers
  allocate each sample and free it once taken (DYNAMIC; a lagging reader's history otherwise
  stays at its largest for ever), writers as rmw_fastrtps makes them by default (synchronous
  publishing since Iron; measured: asynchronous ran the lockstep loop at 0.6 of its speed).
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
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
  <data_writer profile_name="pendulum3d_writer" is_default_profile="true">
    <qos><publishMode><kind>SYNCHRONOUS</kind></publishMode></qos>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </data_writer>
</profiles>
