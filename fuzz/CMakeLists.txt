# Fuzzing. Two builds of the same five targets (one file per target, fuzz/fuzz_TARGET.cpp):
#   FF_BUILD_FUZZ=ON (clang only; the top-level CMakeLists.txt instruments every target with
#   -fsanitize=fuzzer-no-link,address,undefined): libFuzzer executables fuzz_TARGET, run by
#   scripts/fuzz TARGET SECONDS, seeded from tests/fixtures/.
#   FF_BUILD_TESTS=ON: test_fuzz_replay_TARGET, the target's contract replayed on every seed
#   and every past failure (tests/fixtures/fuzz/TARGET/), with the normal compiler.
find_package(nlohmann_json 3 REQUIRED)
if(FF_BUILD_TESTS)
  find_package(GTest REQUIRED)  # imported targets are directory-scoped: ff_add_test needs them here
  include(GoogleTest)
endif()

# ff_add_fuzz_target(TARGET SEEDS dir... LIBS lib...)
function(ff_add_fuzz_target target)
  cmake_parse_arguments(F "" "" "SEEDS;LIBS" ${ARGN})
  set(seeds "")
  foreach(d ${F_SEEDS} tests/fixtures/fuzz/${target})
    string(APPEND seeds "\"${d}\",")
  endforeach()
  if(FF_BUILD_FUZZ)
    add_executable(fuzz_${target} fuzz_${target}.cpp)
    target_link_libraries(fuzz_${target} PRIVATE ${F_LIBS})
    target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_compile_definitions(fuzz_${target} PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    ff_set_warnings(fuzz_${target})
  endif()
  if(FF_BUILD_TESTS)
    ff_add_test(test_fuzz_replay_${target} SOURCES fuzz_${target}.cpp replay_test.cpp
                LIBS ${F_LIBS} LABELS unit)
    target_include_directories(test_fuzz_replay_${target} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_definitions(test_fuzz_replay_${target} PRIVATE "FF_FUZZ_SEEDS=${seeds}")
  endif()
endfunction()

ff_add_fuzz_target(robot_config SEEDS tests/fixtures/config config/robots LIBS ff_config ff_model)
ff_add_fuzz_target(plant_config SEEDS tests/fixtures/plants config/plants LIBS ff_config ff_model)
ff_add_fuzz_target(log_reader SEEDS tests/fixtures/logs LIBS ff_log)
ff_add_fuzz_target(can_frames SEEDS tests/fixtures/can)  # header-only decoders
ff_add_fuzz_target(pendant_request SEEDS tests/fixtures/pendant LIBS nlohmann_json::nlohmann_json)
