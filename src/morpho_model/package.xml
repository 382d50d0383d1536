<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>morpho_model</name>
  <version>0.1.0</version>
  <description>MorphoCopter(4-2) vehicle model: parameters, alpha geometry, inertia, control effectiveness, width, tilt design, four-bar linkage. Pure numpy.</description>
  <maintainer email="maintainers@morphocopter.invalid">MorphoCopter maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>morpho_config</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pymavlink-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
