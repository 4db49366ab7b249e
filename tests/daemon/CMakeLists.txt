ff_add_test(daemon_modes_test SOURCES modes_test.cpp LIBS ff_model)
ff_add_test(daemon_recorder_test SOURCES recorder_test.cpp LIBS ff_daemon ff_config)
ff_add_test(daemon_cycle_test SOURCES cycle_test.cpp LIBS ff_daemon ff_config ff_alloc_counter)
ff_add_test(daemon_fault_monitor_test SOURCES fault_monitor_test.cpp LIBS ff_daemon ff_config)
ff_add_test(daemon_gravity_check_test SOURCES gravity_check_test.cpp LIBS ff_daemon ff_config)
ff_add_test(daemon_contact_check_test SOURCES contact_check_test.cpp LIBS ff_daemon ff_config)
ff_add_test(daemon_startup_faults_test SOURCES startup_faults_test.cpp LIBS ff_model)
ff_add_test(daemon_reload_test SOURCES reload_test.cpp LIBS ff_reload ff_config ff_alloc_counter)
# The teaching law on the in-process plant: figures and targets (docs/teaching.md section 4).
ff_add_test(daemon_teach_quality_test SOURCES teach_quality_test.cpp LIBS ff_daemon ff_config)
if(TARGET ff_notify)
  ff_add_test(daemon_notify_test SOURCES notify_test.cpp LIBS ff_notify)
endif()
# The pendant server over real sockets against an in-process cycle at 1 kHz.
find_package(nlohmann_json 3 REQUIRED)
ff_add_test(daemon_pendant_server_test SOURCES pendant_server_test.cpp LIBS ff_pendant ff_config nlohmann_json::nlohmann_json SERIAL)
ff_add_test(daemon_estop_test SOURCES estop_test.cpp LIBS ff_pendant ff_config nlohmann_json::nlohmann_json SERIAL)
# ffctl as a process against that in-process server.
if(TARGET ffctl)
  ff_add_test(daemon_ffctl_test SOURCES ffctl_test.cpp LIBS ff_pendant ff_reload ff_config nlohmann_json::nlohmann_json
              LABELS process SERIAL)
  target_compile_definitions(daemon_ffctl_test PRIVATE FFCTL_EXE="$<TARGET_FILE:ffctl>")
  add_dependencies(daemon_ffctl_test ffctl)
endif()

# Process-level tests of forcefreed (docs/design.md contracts: exit 0 valid, 2 invalid with
# FILE:LINE:COL: message, 1 runtime failure).
if(NOT TARGET forcefreed)
  return()
endif()
set(run ${CMAKE_CURRENT_SOURCE_DIR}/run_forcefreed.cmake)
function(ff_cli_test name rc)
  cmake_parse_arguments(C "" "STDERR;STDOUT" "ARGS" ${ARGN})
  list(JOIN C_ARGS "|" args)  # a ;-list would be split into separate add_test arguments
  set(defs -DEXE=$<TARGET_FILE:forcefreed> "-DARGS=${args}" -DEXPECT_RC=${rc})
  if(C_STDERR)
    list(APPEND defs "-DEXPECT_STDERR=${C_STDERR}")
  endif()
  if(C_STDOUT)
    list(APPEND defs "-DEXPECT_STDOUT=${C_STDOUT}")
  endif()
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} ${defs} -P ${run})
  set_tests_properties(${name} PROPERTIES LABELS "process")
endfunction()

# Every broken fixture: exit 2 and errors that start with the fixture's path:line:col:.
file(GLOB fixtures CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/fixtures/config/*.yaml)
foreach(f IN LISTS fixtures)
  get_filename_component(stem ${f} NAME_WE)
  ff_cli_test(forcefreed_check_rejects_${stem} 2 ARGS --config ${f} --check
              STDERR "^[^\n]*${stem}\\.yaml:[1-9][0-9]*:[1-9][0-9]*: ")
endforeach()

# The shipped robots: exit 0 and the one-line summary.
ff_cli_test(forcefreed_check_accepts_industrial_robot 0
            ARGS --config ${PROJECT_SOURCE_DIR}/config/robots/industrial-6kg-1400mm.yaml --check
            STDOUT "^industrial-6kg-1400mm: 6 joints, total mass 84\\.5 kg, OK\n$")
ff_cli_test(forcefreed_check_accepts_panda 0
            ARGS --config ${PROJECT_SOURCE_DIR}/config/robots/franka-panda.yaml --check
            STDOUT "^franka-panda: 7 joints, total mass 16\\.1 kg, OK\n$")

ff_cli_test(forcefreed_help_exits_0 0 ARGS --help STDOUT "usage: forcefreed")
ff_cli_test(forcefreed_help_config_prints_schema 0 ARGS --help-config STDOUT "pos_min_deg")
ff_cli_test(forcefreed_rejects_unknown_flag 2 ARGS --chek STDERR "unknown argument '--chek'")
ff_cli_test(forcefreed_rejects_config_without_value 2 ARGS --config STDERR "needs a value")
ff_cli_test(forcefreed_requires_config 2 ARGS --check STDERR "--config FILE is required")
ff_cli_test(forcefreed_reports_missing_file 2 ARGS --config /nonexistent/robot.yaml --check
            STDERR "cannot open")
ff_cli_test(forcefreed_reports_an_unusable_bus 1
            ARGS --config ${PROJECT_SOURCE_DIR}/config/robots/industrial-6kg-1400mm.yaml --bus socketcan:ffnonexistent0
            STDERR "socketcan:ffnonexistent0")
ff_add_test(daemon_cycle_external_torque_test SOURCES cycle_external_torque_test.cpp LIBS ff_daemon ff_config ff_alloc_counter)
