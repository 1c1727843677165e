# engine/ihdr:  sail_ihdr  — IHDR, the brute-force regressor, mmap'd arenas
# engine/agent: sail_agent — cognitive mapping, PUQ, value system, attention, two levels
foreach(dir ihdr agent)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
