# Real SocketCAN tests inside a QEMU guest (Debian kernel with can/can-raw/vcan), for hosts whose
# kernel has no CAN. Skips (CTest SKIP_RETURN_CODE 77) with a message naming scripts/vm-prepare
# when qemu, busybox-static or the prepared kernel are missing. Label: vm.
if(TARGET test_bus AND TARGET test_master AND TARGET test_master_alloc)
  add_test(NAME vm_socketcan_bus_suite
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run-vm-tests.sh $<TARGET_FILE:test_bus>)
  # Guest socket buffers of 4 MiB by default (as run-hil-vcan.sh): with the kernel's ~200 KiB a
  # vCPU stall on a loaded host overflowed the reader of concurrent_writers_each_arrive_in_their_order
  # (its last frames dropped, counted). The slow-reader test sets its own tiny SO_RCVBUF.
  set_tests_properties(vm_socketcan_bus_suite PROPERTIES
    ENVIRONMENT "FF_VM_GTEST_ARGS=--gtest_filter=-SocketCan.reports_missing_kernel_support_clearly;FF_VM_PRE=echo 8388608 > /proc/sys/net/core/rmem_max && echo 4194304 > /proc/sys/net/core/rmem_default"
    SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS "vm" RUN_SERIAL TRUE)
  add_test(NAME vm_socketcan_master
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run-vm-tests.sh $<TARGET_FILE:test_master> $<TARGET_FILE:test_master_alloc>)
  set_tests_properties(vm_socketcan_master PROPERTIES
    # Behaviour, not jitter, in a TCG guest: 20 ms rig period, and the deadline-precision test
    # (late vs missing) stays on the host.
    ENVIRONMENT "FF_VM_ENV=FF_RIG_SOCKETCAN=1 FF_RIG_PERIOD_MS=20;FF_VM_GTEST_ARGS=--gtest_filter=-Master.late_tpdos_are_reported_late_not_missing"
    SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS "vm" RUN_SERIAL TRUE)
endif()

# master + ffsim (two processes) on vcan0..2 in the guest: start-up to Operation enabled with
# gravity hold, and the lockstep dynamics against the in-process plant. TCG jitter: 20 ms
# period and a 500 ms drive watchdog.
if(TARGET test_ffsim AND TARGET ffsim)
  add_test(NAME vm_socketcan_ffsim
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run-vm-tests.sh $<TARGET_FILE:test_ffsim>)
  set_tests_properties(vm_socketcan_ffsim PROPERTIES
    ENVIRONMENT "FF_VM_FILES=$<TARGET_FILE:ffsim>=/opt/ffsim/ffsim ${PROJECT_SOURCE_DIR}/config=/opt/ffsim/config;FF_VM_ENV=FF_RIG_SOCKETCAN=1 FF_RIG_PERIOD_MS=20 FF_FFSIM_EXE=/opt/ffsim/ffsim FF_FFSIM_CONFIG=/opt/ffsim/config FF_FFSIM_EXTRA=--watchdog-ms,500;FF_VM_GTEST_ARGS=--gtest_filter=Ffsim.all_six*:Ffsim.constant_torque*:Ffsim.injected_emcy*"
    SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS "vm" RUN_SERIAL TRUE)
endif()

# The candump log decoder and bus checks of the vcan HIL scenarios, on hand-written logs.
add_library(ff_vm_candump STATIC candump_log.cpp)
target_include_directories(ff_vm_candump PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(ff_vm_candump PUBLIC forcefree::drivers)
ff_set_warnings(ff_vm_candump)
ff_add_test(test_candump_log SOURCES candump_log_test.cpp LIBS ff_vm_candump LABELS drivers)

# The daemon's HIL scenarios on real SocketCAN (vcan0 and vcan0..2) with candump checking the
# bus: test_hil_vcan runs only through run-hil-vcan.sh (in the QEMU guest, or on a host whose
# kernel has CAN), never as a plain CTest entry (it needs vcan interfaces).
if(TARGET ff_hil_process)
  add_executable(test_hil_vcan hil_vcan_test.cpp)
  target_link_libraries(test_hil_vcan PRIVATE ff_vm_candump ff_hil_process ff_config ff_log nlohmann_json::nlohmann_json
                        GTest::gtest GTest::gtest_main)
  target_compile_definitions(test_hil_vcan PRIVATE FF_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FORCEFREED_EXE="$<TARGET_FILE:forcefreed>" FFSIM_EXE="$<TARGET_FILE:ffsim>" FFCTL_EXE="$<TARGET_FILE:ffctl>")
  ff_set_warnings(test_hil_vcan)
  add_dependencies(test_hil_vcan forcefreed ffsim ffctl)
  add_test(NAME vm_hil_vcan
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run-hil-vcan.sh --build ${PROJECT_BINARY_DIR}
            --test $<TARGET_FILE:test_hil_vcan> --forcefreed $<TARGET_FILE:forcefreed> --ffsim $<TARGET_FILE:ffsim>
            --ffctl $<TARGET_FILE:ffctl>)
  set_tests_properties(vm_hil_vcan PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS "vm" RUN_SERIAL TRUE)
endif()
