# Interface include directories that the PyPI wheels of ROS 2 get wrong for this kind of build.
# On a regular ROS 2 install both functions change nothing.

# Rewrites INTERFACE_INCLUDE_DIRECTORIES of `target`: entries for which `rule` says DROP are
# removed, BUILD_ONLY ones are kept for this build alone ($<BUILD_INTERFACE:...>).
function(_rewrite_interface_include_dirs target rule)
  get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT dirs)
    return()
  endif()
  set(kept "")
  foreach(dir IN LISTS dirs)
    cmake_language(CALL ${rule} "${dir}" verdict)
    if(verdict STREQUAL "DROP")
      message(STATUS "feature_localizer: dropping include dir ${dir} of ${target}")
    elseif(verdict STREQUAL "BUILD_ONLY")
      list(APPEND kept "$<BUILD_INTERFACE:${dir}>")
    else()
      list(APPEND kept "${dir}")
    endif()
  endforeach()
  set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
endfunction()

function(_drop_if_missing dir out)
  if(dir MATCHES "^\\$<" OR EXISTS "${dir}")
    set(${out} KEEP PARENT_SCOPE)
  else()
    set(${out} DROP PARENT_SCOPE)
  endif()
endfunction()

function(_build_only_if_in_source dir out)
  string(FIND "${dir}" "${CMAKE_SOURCE_DIR}/" at)
  if(at EQUAL 0)
    set(${out} BUILD_ONLY PARENT_SCOPE)
  else()
    set(${out} KEEP PARENT_SCOPE)
  endif()
endfunction()

# The wheels export the Python generator targets of their message packages with the include
# directory of the machine that built them (/opt/python/...), which does not exist elsewhere;
# CMake refuses to generate with a non-existent interface include directory.
function(drop_missing_include_dirs)
  foreach(pkg IN LISTS ARGN)
    if(TARGET ${pkg}::${pkg}__rosidl_generator_py)
      _rewrite_interface_include_dirs(${pkg}::${pkg}__rosidl_generator_py _drop_if_missing)
    endif()
  endforeach()
endfunction()

# With the virtual environment inside the repository (.venv/) and the repository built in place,
# numpy's include directory lies in the source tree, which CMake forbids in an exported target.
function(keep_source_tree_includes_out_of_export target)
  _rewrite_interface_include_dirs(${target} _build_only_if_in_source)
endfunction()
