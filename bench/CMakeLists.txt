# Benchmarks (Google Benchmark): each binary prints `ratio <name>: <value>` and
# `figure <name>: <value>` lines after the table. Not part of CTest: run them by hand
# (README "Benchmarks") on a quiet machine.
find_package(benchmark REQUIRED)

add_library(ff_bench_common STATIC bench_common.cpp)
target_include_directories(ff_bench_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(ff_bench_common PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(ff_bench_common PUBLIC ff_model ff_config benchmark::benchmark)
ff_set_warnings(ff_bench_common)

add_executable(bench_model bench_model.cpp)
target_link_libraries(bench_model PRIVATE ff_bench_common ff_kdl_reference)
ff_set_warnings(bench_model)

# bench_lab: model lab core (log v1 parse of a generated 600 000-row log, streamed LS on a
# 600 000 x 10 regressor vs numpy's lstsq). Prints "figure ..." and "ratio ls_vs_numpy: ..." lines.
add_executable(bench_lab bench_lab.cpp)
target_link_libraries(bench_lab PRIVATE ff_lab ff_modellab benchmark::benchmark)
target_compile_definitions(bench_lab PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
ff_set_warnings(bench_lab)

# bench_drivers: one master cycle on the sim bus with 6 fake drives answering; ffsim's
# real-time factor on the demo plant (master in lockstep, as fast as possible).
add_executable(bench_drivers bench_drivers.cpp)
target_link_libraries(bench_drivers PRIVATE forcefree::drivers ff_ffsim ff_daemon_io benchmark::benchmark)
target_compile_definitions(bench_drivers PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(bench_drivers PRIVATE ${PROJECT_SOURCE_DIR}/tests/drivers)
ff_set_warnings(bench_drivers)

# bench_latency: the RT loop's wake-up latency side by side with cyclictest (not Google
# Benchmark: a long run with its own output; see the file header).
add_executable(bench_latency bench_latency.cpp)
target_compile_definitions(bench_latency PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_latency PRIVATE ff_daemon ff_config ff_rt)
ff_set_warnings(bench_latency)

# bench_daemon: the daemon's cycle (master + ControlCycle + RtLoop, as forcefreed wires them)
# against ffsim's 6 drives on a sim bus: compute time in hold and teach, and the pendant
# socket under a flood with its effect on the cycle's latency (own output, see the file header).
find_package(nlohmann_json 3 REQUIRED)
add_executable(bench_daemon bench_daemon.cpp)
target_compile_definitions(bench_daemon PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}" FFSIM_EXE="$<TARGET_FILE:ffsim>")
target_include_directories(bench_daemon PRIVATE ${PROJECT_SOURCE_DIR}/tests/drivers)
target_link_libraries(bench_daemon PRIVATE ff_daemon_io ff_pendant ff_ffsim ff_config ff_rt nlohmann_json::nlohmann_json)
add_dependencies(bench_daemon ffsim)
ff_set_warnings(bench_daemon)

# bench_teach: the teaching benchmark (issue 10): forcefreed + ffsim + ffctl as processes on the
# demo plant with the true friction scaled, figures from ffsim's truth log (own output, see the
# file header). `bench_teach --short` is also a CTest test (tests/hil, label hil).
if(TARGET forcefreed AND TARGET ffsim AND TARGET ffctl)
  add_executable(bench_teach bench_teach.cpp ${PROJECT_SOURCE_DIR}/tests/hil/process.cpp)
  target_compile_definitions(bench_teach PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FORCEFREED_EXE="$<TARGET_FILE:forcefreed>" FFSIM_EXE="$<TARGET_FILE:ffsim>" FFCTL_EXE="$<TARGET_FILE:ffctl>")
  target_include_directories(bench_teach PRIVATE ${PROJECT_SOURCE_DIR}/tests/hil)
  target_link_libraries(bench_teach PRIVATE ff_config ff_log nlohmann_json::nlohmann_json)
  add_dependencies(bench_teach forcefreed ffsim ffctl)
  ff_set_warnings(bench_teach)
endif()

# bench_rigid_body: ffmodel identify --rigid-body on the Panda log (shared/data/real), in process.
add_executable(bench_rigid_body bench_rigid_body.cpp)
target_link_libraries(bench_rigid_body PRIVATE ff_modellab)
target_compile_definitions(bench_rigid_body PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
ff_set_warnings(bench_rigid_body)

# bench_force: sensorless external torque and flange wrench (issue 11) against the plant's
# truth in process, in the layout of thesis 001 Table 8.2 (own output, see the file header).
add_executable(bench_force bench_force.cpp)
target_link_libraries(bench_force PRIVATE ff_model ff_config ff_log ff_modellab)
target_compile_definitions(bench_force PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
ff_set_warnings(bench_force)

# bench_fit: ffmodel fit on a generated 600 000-row, 6-joint log (PlantSim, tests/tools/lab_sim.hpp).
add_executable(bench_fit bench_fit.cpp)
target_link_libraries(bench_fit PRIVATE ff_modellab ff_config ff_model)
target_include_directories(bench_fit PRIVATE ${PROJECT_SOURCE_DIR}/tests/tools)
target_compile_definitions(bench_fit PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
ff_set_warnings(bench_fit)
