# One folder per benchmark family; each builds Google Benchmark or standalone
# programs whose output (JSON + a table) is recorded in docs/.
foreach(dir audio ihdr agent daemon storage teach speech)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
