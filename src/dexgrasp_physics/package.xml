<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_physics</name>
  <version>0.1.0</version>
  <description>The Physics Discriminator in MuJoCo: contact-aware refinement, the six-direction acceleration test
    and the penetration depth of dexterous grasps, as a library, a ROS 2 node (ValidateGrasps) and CLIs.</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>dexgrasp_msgs</exec_depend>
  <exec_depend>dexgrasp_hands</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
