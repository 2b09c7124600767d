<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of a real-time rig (graph/dds_transport.py): UDP on
  the loopback interface only, discovery by unicast to the local ports of participants
  0..31 of the domain, no shared-memory transport.

  Why: with the shared-memory transport (what rmw_fastrtps configures for
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) a participant's user data stopped for about
  0.3 s, now and then, while another participant joined the domain: the controllers
  heard no sensor block and the plant no command for 142 blocks at 500 Hz (docs/graph.md,
  "The DDS transport of a real-time graph"). Over loopback UDP none did. Loopback only,
  as the rig's own LOCALHOST default: nothing leaves the machine.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gear_whine_realtime" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>loopback_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
