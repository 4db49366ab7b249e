# Process-level tests: ffsim + forcefreed + ffctl on a sim: bus (label hil).
if(NOT (TARGET forcefreed AND TARGET ffsim AND TARGET ffctl))
  return()
endif()
find_package(nlohmann_json 3 REQUIRED)
add_library(ff_hil_process STATIC process.cpp)
target_include_directories(ff_hil_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
ff_set_warnings(ff_hil_process)

ff_add_test(hil_daemon_test SOURCES daemon_hil_test.cpp
            LIBS ff_hil_process ff_log ff_config nlohmann_json::nlohmann_json LABELS hil SERIAL)
target_compile_definitions(hil_daemon_test PRIVATE
  FORCEFREED_EXE="$<TARGET_FILE:forcefreed>" FFSIM_EXE="$<TARGET_FILE:ffsim>" FFCTL_EXE="$<TARGET_FILE:ffctl>")
add_dependencies(hil_daemon_test forcefreed ffsim ffctl)

# The teaching benchmark's short version (bench/bench_teach.cpp --short): nominal friction,
# joints 1 and 2: what any acceptable law must do (hold does not move, no drift at rest at
# nominal friction, every figure produced) and the issue-10 targets (--assert-targets: drag
# ratio <= 0.20, lurch <= 33 deg/s, limit overshoot <= 0.5 deg, recovered), all on simulated time.
if(FF_BUILD_BENCH)
  add_test(NAME hil_bench_teach_short COMMAND bench_teach --short --assert-targets)
  set_tests_properties(hil_bench_teach_short PROPERTIES LABELS hil RUN_SERIAL TRUE TIMEOUT 1200)
endif()
