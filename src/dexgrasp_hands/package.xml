<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_hands</name>
  <version>0.1.0</version>
  <description>The five MultiDex hands (loader, mended models, batched FK, hand point clouds), object loading and the
    PointCloud2 conversions shared by all DexGrasp nodes, the way ROS robots ship a *_description package.</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>dexgrasp_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
