<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenamespace="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>morpho_config</name>
  <version>0.1.0</version>
  <description>The MorphoCopter stack's shipped configuration (vehicle file, node parameter files, missions, worlds, faults, scenarios, PX4 airframe, Fast DDS profile), installed into share/morpho_config/config, and the lookup every package uses to find it.</description>
  <maintainer email="maintainers@morphocopter.invalid">MorphoCopter maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
