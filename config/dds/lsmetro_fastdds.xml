<?xml version="1.0" encoding="UTF-8" ?>
<!--
  lsmetro_ros's Fast DDS profile (Fast DDS 3.x), loaded by lsmetro_ros/nodes/_dds.py as
  FASTDDS_DEFAULT_PROFILES_FILE. Everything stays on this host (docs/security.md):

  * shm_big: shared memory, a 256 MB segment and 64 MB messages (the globalizer's 28 MB
    clouds cross it in one piece);
  * udp_loopback: UDPv4 on 127.0.0.1 only (the interface allow-list), for discovery and for
    the processes that cannot map the segment; it tries the ports of the first 32
    participants of the domain as initial peers (Fast DDS's default is 4, fewer than the
    processes of one cell graph);
  * no builtin transports: they add a UDPv4 transport on every interface;
  * discovery: unicast on 127.0.0.1 with 127.0.0.1 as the initial peer, and no multicast
    locator (a multicast socket is bound to the group address or to 0.0.0.0).

  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST is carried out by these locators: nodes/_dds.py
  hands the range to them (SYSTEM_DEFAULT), because rmw_fastrtps' own LOCALHOST set-up adds
  an any-address discovery locator, for which Fast DDS 3.2 opens sending sockets on 0.0.0.0
  and on every external interface despite the allow-list.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>shm_big</transport_id>
        <type>SHM</type>
        <segment_size>268435456</segment_size>
        <maxMessageSize>67108864</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaces>
          <allowlist>
            <interface name="127.0.0.1" netmask_filter="OFF"/>
          </allowlist>
        </interfaces>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="lsmetro_local" is_default_profile="true">
      <rtps>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>shm_big</transport_id>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
