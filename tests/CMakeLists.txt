# One folder per layer; each folder registers its tests with sail_test().
foreach(dir util audio ihdr agent storage protocol sim daemon client integration teach fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
