find_package(GTest REQUIRED)
include(GoogleTest)

# ff_add_test(name SOURCES... LIBS ...): one gtest binary, its tests registered with CTest.
function(ff_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FF_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  ff_set_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${T_LABELS}")
endfunction()

foreach(dir model config drivers rt daemon tools hil vm)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
