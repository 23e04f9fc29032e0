cmake_minimum_required(VERSION 3.21)
project(adroit_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/RunEpisode.action"
  DEPENDENCIES action_msgs
)

# The ROS 2 wheels' exported targets name include directories of the machine that built
# them (/opt/python/...); CMake refuses a target whose include directory does not exist.
# Keep only the directories that exist here: this interpreter's own are added by
# rosidl_generator_py, which finds Python and NumPy itself.
get_property(imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(target IN LISTS imported)
  get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  if(dirs)
    set(kept "")
    foreach(dir IN LISTS dirs)
      if(EXISTS "${dir}" OR dir MATCHES "\\$<")
        list(APPEND kept "${dir}")
      endif()
    endforeach()
    set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
