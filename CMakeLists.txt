cmake_minimum_required(VERSION 3.20)
project(feature_localizer)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

include(cmake/wheel_include_dirs.cmake)
drop_missing_include_dirs(std_msgs geometry_msgs builtin_interfaces)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/DecomposedHomography.msg
  msg/FrameStatistics.msg
  msg/LocalizationError.msg
  DEPENDENCIES std_msgs geometry_msgs
)
keep_source_tree_includes_out_of_export(${PROJECT_NAME}__rosidl_generator_py)

# rosidl already installs the generated `feature_localizer.msg` Python package with
# ament_python_install_package(); a second call for the same name would clash, so the
# hand-written sources are installed beside it into the same package directory.
install(DIRECTORY ${PROJECT_NAME}/
  DESTINATION ${PYTHON_INSTALL_DIR}/${PROJECT_NAME}
  PATTERN "__pycache__" EXCLUDE
  PATTERN "*.pyc" EXCLUDE
)

include(cmake/python_executable.cmake)
# Node executables, found by `ros2 run feature_localizer <name>`.
foreach(node bag_replay_node image_undistort_node picture_align_node
    extractor_descriptor_evaluator_node position_rotation_transform_node
    camera_visualisation_node)
  feature_localizer_python_executable(${node}
    "from feature_localizer.nodes.executables import run" "run('${node}')")
endforeach()
# The command line, on PATH once the install space is sourced.
feature_localizer_python_executable(feature-localizer
  "from feature_localizer.cli.main import main" "main()" DESTINATION bin)

install(DIRECTORY config launch DESTINATION share/${PROJECT_NAME})
# the scenario manifests, not the datasets generated beside them
file(GLOB SCENARIO_MANIFESTS ${CMAKE_CURRENT_SOURCE_DIR}/bags/*.yaml)
install(FILES ${SCENARIO_MANIFESTS} bags/README.md DESTINATION share/${PROJECT_NAME}/bags)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
