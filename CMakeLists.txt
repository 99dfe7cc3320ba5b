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
  msg/FrameTiming.msg
  msg/LocalizationError.msg
  DEPENDENCIES std_msgs geometry_msgs
)
keep_source_tree_includes_out_of_export(${PROJECT_NAME}__rosidl_generator_py)

# The Python package (modules, console scripts, data files) is declared once, in setup.py, which
# pip follows too. Here setuptools installs that declaration into this prefix, as colcon installs
# an ament_python package: the modules beside the `feature_localizer.msg` that rosidl generated
# (so after rosidl's install rules; our `__init__.py` replaces its empty one), the console
# scripts where `ros2 run` looks, the data files under share/. (A second
# ament_python_install_package() of this name would collide with rosidl's: ros2/rosidl_python#141.)
include(cmake/setup_py_install.cmake)
install_setup_py(SCRIPTS_DESTINATION lib/${PROJECT_NAME})
# The commands on PATH once the install space is sourced (`feature-localizer`, as after pip).
ament_environment_hooks(env-hooks/${PROJECT_NAME}_commands.dsv)

if(BUILD_TESTING)
  # `colcon test`: the whole suite, against this install space.
  find_package(ament_cmake_pytest REQUIRED)
  ament_add_pytest_test(${PROJECT_NAME}_suite test
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    TIMEOUT 3600
    APPEND_ENV
      AMENT_PREFIX_PATH=${CMAKE_INSTALL_PREFIX}
      PYTHONPATH=${CMAKE_INSTALL_PREFIX}/${PYTHON_INSTALL_DIR}
      LD_LIBRARY_PATH=${CMAKE_INSTALL_PREFIX}/lib
      PATH=${CMAKE_INSTALL_PREFIX}/lib/${PROJECT_NAME})
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
