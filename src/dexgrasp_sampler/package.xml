<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_sampler</name>
  <version>0.1.0</version>
  <description>MultiHandDiffuser (paper Sec. 3.2): one diffusion model sampling grasps for the five MultiDex hands,
    its training command, a sampling CLI, a benchmark and the sampler_node (SampleGrasps service and topic mode).</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>dexgrasp_msgs</exec_depend>
  <exec_depend>dexgrasp_hands</exec_depend>
  <exec_depend>dexgrasp_physics</exec_depend>
  <exec_depend>dexgrasp_dataset</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
