# Workarounds for building ROS interfaces against the ROS 2 Jazzy PyPI wheels, shared by
# hmmapf_ros (../CMakeLists.txt) and ros_vendor/tf2_msgs. Harmless with a ROS install from apt.

# The wheels export include directories of the machine that built them (/opt/python/...), which
# CMake refuses for imported targets: drop, from every imported target of the calling directory,
# the entries that do not exist here (the real headers come from this interpreter and numpy).
macro(hmmapf_drop_missing_include_dirs)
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
endmacro()

# rosidl_generator_py puts the interpreter's and numpy's include directories on the PUBLIC
# interface of the generated library. With the project-local .venv inside the source tree, CMake
# refuses to export them ("prefixed in the source directory"), and installed consumers never
# need them: keep them for the build only.
function(hmmapf_build_only_python_includes target)
  get_target_property(_py_dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  set(_build_only "")
  foreach(_dir IN LISTS _py_dirs)
    if(_dir MATCHES "^\\$<")
      list(APPEND _build_only "${_dir}")
    else()
      list(APPEND _build_only "$<BUILD_INTERFACE:${_dir}>")
    endif()
  endforeach()
  set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_build_only}")
endfunction()
