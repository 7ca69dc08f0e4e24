<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile quad_ftc's launcher gives every node (unless FASTRTPS_DEFAULT_PROFILES_FILE
  is already set).

  Participant: user data goes over UDP on 127.0.0.1 instead of shared memory: a node killed
  with SIGKILL leaves its shared-memory port behind, and a later participant that reuses that
  port number can lose data into the dead segment (seen here: a recorder that never received
  one node's topics). Over loopback UDP the lockstep round trip measured the same (about
  0.3 ms). Discovery stays as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST sets it (unicast to the
  127.0.0.1 ports of participant ids 0-31, UDP only).

  Discovery: each participant announces itself 20 times at 100 ms when it starts (Fast DDS:
  5), then every 0.5 s (Fast DDS: 3 s). Nodes start at once; one whose first announcements
  went out before a peer had bound its port was known to that peer only at its next periodic
  announcement, so the start of a flight waited up to 3 s (measured: 0.1-3.2 s from the last
  node ready to the first tick, 10 flights; 0.3-1.4 s with these settings). The lease stays
  Fast DDS's 20 s.

  Data writers: a heartbeat every 100 ms instead of Fast DDS's 3 s. A reliable reader only
  acknowledges, and only learns that it missed the last message of a burst, when a heartbeat
  comes. In lockstep the next message waits for the last one, so a datagram lost on loopback
  (a starved process's full socket buffer) stalled the loop for up to 3 s; and a node that
  exits waited out its whole 2 s flush for acknowledgements that only the next heartbeat
  would bring (measured: plant_sim's flush took 2.0 s with 3 s heartbeats, 0.04 s with
  100 ms), leaving a lost last message unrepaired. The price is a 60-byte heartbeat per
  writer and reader ten times a second.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="quad_ftc_localhost_udp" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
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
