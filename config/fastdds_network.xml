<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile quad_ftc gives every node whose graph may span hosts: a discovery range
  other than LOCALHOST or OFF, or ROS_STATIC_PEERS set (quad_ftc/ros/environment.py picks
  it; FASTRTPS_DEFAULT_PROFILES_FILE, when set, wins).

  User data: UDPv4 on every interface (0.0.0.0: each participant offers the addresses of
  its interfaces, those up and running when it starts: Fast DDS does not look again),
  where config/fastdds_localhost.xml pins it to 127.0.0.1, which a peer on another host
  cannot reach (measured: two network namespaces with that profile and SUBNET
  discovery never saw each other's nodes; plant_sim waited 30 s for them). Never shared
  memory, for the localhost profile's reason (a node killed with SIGKILL leaves its port
  behind), and because namespaces or containers on one machine share /dev/shm: here Fast
  DDS sent everything between two namespaces over their veth even with shared memory
  allowed, but test/graph/test_hosts.py's byte count over the veth should not rest on its
  judgement of what is one host. Only the user-data locators are set, not the transports:
  under LOCALHOST rmw_fastrtps installs transports of its own (shared memory and UDPv4)
  next to a profile's, and a UDPv4 transport in the profile as well doubled the bytes on
  the veth and left 2 of 3 test flights waiting for discovery (measured). Metatraffic stays as the discovery range sets it.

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
