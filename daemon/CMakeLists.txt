# ff_daemon: the cycle, modes and the non-RT services of forcefreed (library, so unit tests
# and the process share it); forcefreed: the executable.
add_library(ff_daemon cycle.cpp contact_check.cpp fault_monitor.cpp gravity_check.cpp recorder.cpp)
add_library(forcefree::daemon ALIAS ff_daemon)
target_include_directories(ff_daemon PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_daemon PUBLIC ff_model ff_rt ff_log Threads::Threads)
ff_set_warnings(ff_daemon)

# ff_pendant: the teach-pendant socket server (daemon/pendant_protocol.hpp), non-RT; JSON
# stays out of ff_daemon (the cycle's library).
find_package(nlohmann_json 3 REQUIRED)
add_library(ff_pendant pendant_server.cpp)
add_library(forcefree::pendant ALIAS ff_pendant)
target_link_libraries(ff_pendant PUBLIC ff_daemon Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(ff_pendant PRIVATE FF_VERSION="${PROJECT_VERSION}")
ff_set_warnings(ff_pendant)


# ff_daemon_io: the cycle's DriveIo over the CANopen master (real drives or ffsim).
add_library(ff_daemon_io master_drive_io.cpp)
add_library(forcefree::daemon_io ALIAS ff_daemon_io)
target_link_libraries(ff_daemon_io PUBLIC ff_daemon ff_drivers)
ff_set_warnings(ff_daemon_io)

# ff_notify: the sd_notify client (READY=1, STATUS=, WATCHDOG=1, STOPPING=1) for the
# systemd notifier thread; libsystemd from Debian's libsystemd-dev (scripts/install-deps).
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
add_library(ff_notify notify.cpp)
add_library(forcefree::notify ALIAS ff_notify)
target_include_directories(ff_notify PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_notify PRIVATE PkgConfig::LIBSYSTEMD)
ff_set_warnings(ff_notify)

# ff_reload: ffctl reload / SIGHUP (daemon/reload.hpp): the robot file validated like --check,
# the new model handed to the cycle between two cycles.
add_library(ff_reload reload.cpp)
target_link_libraries(ff_reload PUBLIC ff_daemon ff_config)
ff_set_warnings(ff_reload)

add_executable(forcefreed main.cpp)
target_link_libraries(forcefreed PRIVATE ff_config ff_daemon_io ff_pendant ff_notify ff_reload)
ff_set_warnings(forcefreed)
