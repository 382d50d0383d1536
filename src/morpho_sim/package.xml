<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>morpho_sim</name>
  <version>0.1.0</version>
  <description>MorphoCopter dynamics, a PX4 stand-in speaking MAVLink and a motion-capture emulator.</description>
  <maintainer email="maintainers@morphocopter.invalid">MorphoCopter maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>morpho_model</exec_depend>
  <exec_depend>morpho_msgs_py</exec_depend>
  <exec_depend>morpho_control</exec_depend>
  <exec_depend>morpho_trajectory</exec_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-pymavlink-pip</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- `morpho sim campaign - -scheduler` runs on Dask distributed (Python modules distributed
       and dask). rosdistro has no rosdep key for either (rosdep/python.yaml at 8468e88,
       2026-08-22: no python3-dask, python3-distributed or -pip key), so they are not
       declared here; they come from requirements.lock (pip). Without them the campaign
       still runs on local cores. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>morpho_mavlink_bridge</test_depend>
  <test_depend>std_srvs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
