<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_selector</name>
  <version>0.1.0</version>
  <description>Functional Discriminator and the "grasp this object for 'pour'" service: calls the sampler, physics
    and affordance nodes and publishes the best functional grasp.</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>dexgrasp_msgs</exec_depend>
  <exec_depend>dexgrasp_hands</exec_depend>
  <exec_depend>dexgrasp_sampler</exec_depend>
  <exec_depend>dexgrasp_physics</exec_depend>
  <exec_depend>dexgrasp_affordance</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
