<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile quad_ftc's launcher gives every node (unless FASTRTPS_DEFAULT_PROFILES_FILE
  is already set). User data goes over UDP on 127.0.0.1 instead of shared memory: a node
  killed with SIGKILL leaves its shared-memory port behind, and a later participant that
  reuses that port number can lose data into the dead segment (seen here: a recorder that
  never received one node's topics). Over loopback UDP the lockstep round trip measured the
  same (about 0.3 ms). Discovery stays as ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST sets it.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="quad_ftc_localhost_udp" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
</profiles>
