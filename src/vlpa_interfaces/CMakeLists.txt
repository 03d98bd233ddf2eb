cmake_minimum_required(VERSION 3.8)
project(vlpa_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(nav_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ErrorCode.msg"
  "msg/GeoReference.msg"
  "msg/PointedObject.msg"
  "msg/MissionOptions.msg"
  "msg/MissionRequest.msg"
  "msg/Scene.msg"
  "msg/PlanningGrid.msg"
  "msg/Route.msg"
  "msg/MissionStatus.msg"
  "msg/MissionProgress.msg"
  "msg/ActiveMissions.msg"
  "msg/HomePosition.msg"
  "msg/VehicleState.msg"
  "msg/GeoObstacle.msg"
  "msg/StageProgress.msg"
  "srv/PointObjects.srv"
  "srv/ParseInstruction.srv"
  "srv/OrderWaypoints.srv"
  "srv/UploadMission.srv"
  "srv/ClearMission.srv"
  "srv/StartMission.srv"
  "srv/ReplanMission.srv"
  "action/PlanMission.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs sensor_msgs nav_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
