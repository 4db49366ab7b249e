# Command-line tools: ffmodel (the model lab), ffctl (the teach-pendant client).
foreach(tool ffmodel ffctl)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${tool}/CMakeLists.txt)
    add_subdirectory(${tool})
  endif()
endforeach()
