cmake_minimum_required(VERSION 3.16)
project(auv_reconfig_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TaskSpec.msg"
  "msg/PropulsionConfig.msg"
  "msg/TaskFitness.msg"
  "msg/MissionStatus.msg"
  "msg/ReconfigurationEvent.msg"
  "msg/OptimizerProgress.msg"
  "msg/FaultEvent.msg"
  "msg/EnsembleFitness.msg"
  "msg/RecorderStatus.msg"
  "msg/RecordBatch.msg"
  "srv/Reconfigure.srv"
  "srv/InjectFault.srv"
  DEPENDENCIES geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
