# Installs an executable under lib/<package>/ that runs `main()` of a module of this package with
# the Python interpreter the package was built for, as console_scripts entry points do.
find_package(Python3 REQUIRED COMPONENTS Interpreter)

function(feature_localizer_python_executable name module)
  set(script "${CMAKE_CURRENT_BINARY_DIR}/executables/${name}")
  file(WRITE "${script}"
    "#!${Python3_EXECUTABLE}\n"
    "import sys\n"
    "from ${module} import main\n"
    "sys.exit(main())\n")
  # executable in the build tree too: a --symlink-install links to this very file
  file(CHMOD "${script}" PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE
    GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
  install(PROGRAMS "${script}" DESTINATION lib/${PROJECT_NAME})
endfunction()
