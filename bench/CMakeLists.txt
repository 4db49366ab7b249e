find_package(benchmark REQUIRED)
foreach(b IN ITEMS model)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench_${b}.cpp)
  endif()
endforeach()

# bench_lab: model lab core (log v1 parse of a generated 600 000-row log, streamed LS on a
# 600 000 x 10 regressor vs numpy's lstsq). Prints "figure ..." and "ratio ls_vs_numpy: ..." lines.
add_executable(bench_lab bench_lab.cpp)
target_link_libraries(bench_lab PRIVATE ff_lab benchmark::benchmark)
ff_set_warnings(bench_lab)
