<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vlpa_perception</name>
  <version>0.1.0</version>
  <description>Instruction parsing, VLM pointing backends and obstacle regions for vlpa.</description>
  <maintainer email="maintainers@vlpa.dev">vlpa maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>vlpa_interfaces</exec_depend>
  <exec_depend>vlpa_planning</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-rasterio</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <!-- optional, for the transformers backends: torch, transformers, pillow (requirements.txt) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
