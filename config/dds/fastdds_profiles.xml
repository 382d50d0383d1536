<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the MorphoCopter stack (Fast DDS 2.14, ROS 2 Jazzy rmw_fastrtps_cpp).

  Only the reliable writers' heartbeat period changes: 20 ms instead of Fast DDS's 3 s.
  A RELIABLE reader delivers samples in order. When one sample is lost (shared-memory port
  full, a UDP datagram dropped), every later sample of that writer waits for the repair,
  and the repair starts at the writer's next heartbeat. With 3 s that stalls a 250 Hz topic
  past every timeout of the stack (0.1 s setpoint, 0.1 s odometry). With 20 ms the repair
  comes within about one control period. The heartbeats also make acknowledgements come
  within about 20 ms, which the DDS replay harness waits for (wait_for_all_acked).

  ROS QoS (history, depth, reliability, durability) still comes from the nodes: rmw_fastrtps
  overrides the XML where the two overlap (RMW_FASTRTPS_USE_QOS_FROM_XML unset).

  `morpho run`, `morpho bag replay` and the tests point FASTRTPS_DEFAULT_PROFILES_FILE here
  unless you set it (or FASTDDS_DEFAULT_PROFILES_FILE) yourself. With `ros2 run` in a Jazzy
  install, export it yourself:
    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix morpho_bringup)/share/morpho_bringup/config/dds/fastdds_profiles.xml
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="morpho_default_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>20000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
