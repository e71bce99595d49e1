cmake_minimum_required(VERSION 3.16)
project(tf2_msgs C CXX)

# TFMessage as in ROS 2 Jazzy's tf2_msgs (../README.md). The workarounds for the PyPI wheels are
# shared with hmmapf_ros: ../../cmake/pypi_wheels.cmake.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

include("${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/pypi_wheels.cmake")
hmmapf_drop_missing_include_dirs()

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/TFMessage.msg
  DEPENDENCIES geometry_msgs
)

hmmapf_build_only_python_includes(${PROJECT_NAME}__rosidl_generator_py)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
