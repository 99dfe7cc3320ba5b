# Installs an executable that runs `call` (a Python expression giving the exit status) after
# `import` with the Python interpreter the package was built for, as console_scripts entry points
# do: under lib/<package>/ (where `ros2 run` looks), or under the DESTINATION given (bin for
# commands).
find_package(Python3 REQUIRED COMPONENTS Interpreter)

function(feature_localizer_python_executable name import call)
  cmake_parse_arguments(ARG "" "DESTINATION" "" ${ARGN})
  if(NOT ARG_DESTINATION)
    set(ARG_DESTINATION lib/${PROJECT_NAME})
  endif()
  set(script "${CMAKE_CURRENT_BINARY_DIR}/executables/${name}")
  file(WRITE "${script}"
    "#!${Python3_EXECUTABLE}\n"
    "import sys\n"
    "${import}\n"
    "sys.exit(${call})\n")
  # executable in the build tree too: a --symlink-install links to this very file
  file(CHMOD "${script}" PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
    GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
  install(PROGRAMS "${script}" DESTINATION ${ARG_DESTINATION})
endfunction()
