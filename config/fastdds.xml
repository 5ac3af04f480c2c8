<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS defaults for the suite's processes (auv-reconfig mission and mission.launch.py
     point FASTRTPS_DEFAULT_PROFILES_FILE here unless the shell names a profile file).

     Reliable writers announce what they sent every 50 ms instead of Fast DDS's 3 s: a
     sample dropped on a busy machine is repaired within a few heartbeats, and a closing
     node's wait for its subscribers' acknowledgements ends in milliseconds instead of
     running out (measured here: 1.7 s with the 3 s default, 0.01 s with 50 ms). ROS QoS
     (reliability, durability, history, depth) still comes from each node's code. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="auv_reconfig_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
