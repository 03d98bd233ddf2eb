<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vlpa_planning</name>
  <version>0.1.0</version>
  <description>Geo maths, obstacle grid, TSP ordering and A* refinement for vlpa.</description>
  <maintainer email="maintainers@vlpa.dev">vlpa maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>vlpa_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-geographiclib</exec_depend>
  <exec_depend>python3-pyproj</exec_depend>
  <!-- pyvrp: pip only (no rosdep key); requirements.txt pins it -->
  <!-- fast-tsp (the reference TSP solver of the benchmark) comes from pip: requirements.txt -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
