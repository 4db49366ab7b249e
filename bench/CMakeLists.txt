find_package(benchmark REQUIRED)
foreach(b IN ITEMS model)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_${b}.cpp)
  endif()
endforeach()

# bench_drivers: one master cycle on the sim bus with 6 fake drives answering.
if(TARGET ff_drivers)
  add_executable(bench_drivers bench_drivers.cpp)
  target_link_libraries(bench_drivers PRIVATE forcefree::drivers benchmark::benchmark)
  target_include_directories(bench_drivers PRIVATE ${PROJECT_SOURCE_DIR}/tests/drivers)
  ff_set_warnings(bench_drivers)
endif()
