cmake_minimum_required(VERSION 3.8)
project(dexgrasp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(shape_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GraspQuality.msg"
  "msg/Grasp.msg"
  "msg/GraspArray.msg"
  "msg/AffordanceMap.msg"
  "msg/StageTiming.msg"
  "srv/SampleGrasps.srv"
  "srv/ValidateGrasps.srv"
  "srv/SegmentAffordance.srv"
  "srv/PlanFunctionalGrasp.srv"
  "action/PlanFunctionalGrasp.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs shape_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
