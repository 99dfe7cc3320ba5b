# install_setup_py(SCRIPTS_DESTINATION <dir>)
#
# Installs the Python package that setup.py (next to CMakeLists.txt) declares: what colcon runs for
# an ament_python package, from CMake. Modules go to PYTHON_INSTALL_DIR (where rosidl put the
# generated messages), console scripts to SCRIPTS_DESTINATION, data files under the prefix
# (share/<package>/...). Nothing is listed here: setup.py is the one declaration.
find_package(Python3 REQUIRED COMPONENTS Interpreter)

function(install_setup_py)
  cmake_parse_arguments(ARG "" "SCRIPTS_DESTINATION" "" ${ARGN})
  if(NOT ARG_SCRIPTS_DESTINATION)
    message(FATAL_ERROR "install_setup_py(): SCRIPTS_DESTINATION is required")
  endif()
  set(work "${CMAKE_CURRENT_BINARY_DIR}/setup_py")
  file(MAKE_DIRECTORY "${work}")
  install(CODE "
    set(prefix \"\${CMAKE_INSTALL_PREFIX}\")
    set(package_dir \"\${prefix}/${PYTHON_INSTALL_DIR}/${PROJECT_NAME}\")
    # (--force: over rosidl's newer empty __init__.py.) A --symlink-install links rosidl's files
    # into the build tree: copy beside them, not through them.
    file(GLOB_RECURSE installed LIST_DIRECTORIES false \"\${package_dir}/*.py\")
    foreach(file IN LISTS installed)
      if(IS_SYMLINK \"\${file}\")
        file(REMOVE \"\${file}\")
      endif()
    endforeach()
    set(root)
    if(DEFINED ENV{DESTDIR} AND NOT \"\$ENV{DESTDIR}\" STREQUAL \"\")
      set(root --root \"\$ENV{DESTDIR}\")
    endif()
    # from scratch: no module deleted from the sources survives in setuptools' build tree
    file(REMOVE_RECURSE \"${work}/build\")
    message(STATUS \"setup.py: installing ${PROJECT_NAME} into \${prefix}\")
    execute_process(
      COMMAND \"${Python3_EXECUTABLE}\" setup.py --quiet
        egg_info --egg-base \"${work}\"
        build --build-base \"${work}/build\"
        install --force --prefix \"\${prefix}\" \${root}
          --install-lib \"\${prefix}/${PYTHON_INSTALL_DIR}\"
          --install-scripts \"\${prefix}/${ARG_SCRIPTS_DESTINATION}\"
          --install-data \"\${prefix}\"
          --single-version-externally-managed --record \"${work}/installed_files.txt\"
      WORKING_DIRECTORY \"${CMAKE_CURRENT_SOURCE_DIR}\"
      RESULT_VARIABLE status OUTPUT_VARIABLE output ERROR_VARIABLE output)
    # setuptools' notes (the deprecation of `setup.py install` among them) only when it failed
    if(NOT status EQUAL 0)
      message(FATAL_ERROR \"setup.py install of ${PROJECT_NAME} failed (status \${status}):\\n\${output}\")
    endif()
  ")
endfunction()
