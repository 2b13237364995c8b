<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dexgrasp_dataset</name>
  <version>0.1.0</version>
  <description>MultiDex-style grasp synthesis (Differentiable Force Closure energy, annealed RMSProp steps) for
    the five MultiDex hands, and the versioned grasp dataset format and loader the training code reads.</description>
  <maintainer email="dev@dexgrasp.invalid">DexGrasp developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>dexgrasp_hands</exec_depend>
  <exec_depend>dexgrasp_physics</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
