<?xml version="1.0" encoding="UTF-8"?>
<!--
  The ADROIT nodes' default Fast DDS (2.14) participant: every socket on 127.0.0.1, discovery
  by unicast to the other participants on this host, no multicast, and shared memory for data
  between local processes. adroit_msgs_py.dds points FASTRTPS_DEFAULT_PROFILES_FILE here unless
  the user widens discovery with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (README, several machines).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>adroit_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- As rmw_fastrtps's LOCALHOST range: initial peers reach participants 0..31 of the host. -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>adroit_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="adroit_loopback" is_default_profile="true">
    <rtps>
      <builtin>
        <!-- A unicast discovery locator and no multicast one: Fast DDS then opens no multicast socket. -->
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
      <userTransports>
        <transport_id>adroit_loopback_udp</transport_id>
        <transport_id>adroit_shm</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
