cmake_minimum_required(VERSION 3.8)
project(sma_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

# Every interface file present is generated: add a .msg to msg/, a .srv to
# srv/ or an .action to action/ and rebuild (./sma setup). CONFIGURE_DEPENDS re-runs the glob on each
# build, so a new file is picked up without touching this file. An interface
# that uses another package's types needs that package in DEPENDENCIES below
# and a <depend> in package.xml.
file(GLOB _sma_msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
file(GLOB _sma_srv_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
file(GLOB _sma_action_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/action/*.action")
list(SORT _sma_msg_files)
list(SORT _sma_srv_files)
list(SORT _sma_action_files)
if(NOT _sma_msg_files AND NOT _sma_srv_files)
  message(FATAL_ERROR "sma_msgs: no msg/*.msg or srv/*.srv files found")
endif()

# An action's goal, result and feedback need action_msgs (goal ids, status).
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_sma_msg_files}
  ${_sma_srv_files}
  ${_sma_action_files}
  DEPENDENCIES builtin_interfaces std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)

ament_package()
