<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>morpho_bringup</name>
  <version>0.1.0</version>
  <description>The `morpho` CLI and the node-graph runner for the MorphoCopter stack.</description>
  <maintainer email="maintainers@morphocopter.invalid">MorphoCopter maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>morpho_config</exec_depend>
  <exec_depend>morpho_model</exec_depend>
  <exec_depend>morpho_msgs_py</exec_depend>
  <exec_depend>morpho_trajectory</exec_depend>
  <exec_depend>morpho_control</exec_depend>
  <exec_depend>morpho_mavlink_bridge</exec_depend>
  <exec_depend>morpho_sim</exec_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-pymavlink-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
