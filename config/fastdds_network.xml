<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile quad_ftc gives every node whose graph may span hosts: a discovery range
  other than LOCALHOST or OFF, or ROS_STATIC_PEERS set (quad_ftc/ros/environment.py picks it;
  FASTRTPS_DEFAULT_PROFILES_FILE, when set, wins).

  Transport: UDPv4 only, no shared memory (useBuiltinTransports false). Fast DDS takes a
  remote participant for one on this host when their GUID prefixes say so, and then
  offers it shared memory; two network namespaces or containers on one machine share
  /dev/shm, so their "hosts" would talk through it and never over the network between them
  (test/test_hosts.py counts the bytes on the veth between two namespaces), and a node
  killed with SIGKILL leaves its shared-memory port behind (config/fastdds_localhost.xml).
  User data is not pinned to 127.0.0.1 as in the localhost profile: every participant
  offers the addresses of its interfaces, which is what a peer on another host needs. The
  interfaces can be narrowed with an interfaceWhiteList in a profile of your own.

  Discovery announcements and writer heartbeats as in config/fastdds_localhost.xml, for the
  same reasons (its comments give the measurements): 20 announcements at 100 ms at start,
  then every 0.5 s; a heartbeat every 100 ms.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="quad_ftc_network_udp" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>0.0.0.0</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="quad_ftc_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
