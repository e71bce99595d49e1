cmake_minimum_required(VERSION 3.16)
project(tf2_msgs C CXX)

# TFMessage as in ROS 2 Jazzy's tf2_msgs (../README.md). The workarounds for the PyPI wheels
# are those of hmmapf_ros's own CMakeLists.txt.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# The wheels export include directories of the machine that built them: drop those missing.
get_property(_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _imported_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    set(_kept "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      endif()
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/TFMessage.msg
  DEPENDENCIES geometry_msgs
)

# Keep the interpreter's and numpy's include directories for the build only (the project-local
# .venv lies inside the source tree, which CMake refuses to export).
set(_py_lib ${PROJECT_NAME}__rosidl_generator_py)
get_target_property(_py_dirs ${_py_lib} INTERFACE_INCLUDE_DIRECTORIES)
set(_py_dirs_build_only "")
foreach(_dir IN LISTS _py_dirs)
  if(_dir MATCHES "^\\$<")
    list(APPEND _py_dirs_build_only "${_dir}")
  else()
    list(APPEND _py_dirs_build_only "$<BUILD_INTERFACE:${_dir}>")
  endif()
endforeach()
set_target_properties(${_py_lib} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_py_dirs_build_only}")

ament_export_dependencies(rosidl_default_runtime)
ament_package()
