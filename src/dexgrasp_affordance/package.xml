<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_affordance</name>
  <version>0.1.0</version>
  <description>Open-vocabulary affordance segmentation of object point clouds (OpenAD-style PointNet++ features
    scored against frozen MiniLM label embeddings), its procedural part-labelled training data, training and
    evaluation commands, a segmentation CLI and the affordance_node serving SegmentAffordance.</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>dexgrasp_msgs</exec_depend>
  <exec_depend>dexgrasp_hands</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
