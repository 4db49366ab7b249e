# ff_daemon: the cycle, modes and the non-RT services of forcefreed (library, so unit tests
# and the process share it); forcefreed: the executable.
add_library(ff_daemon cycle.cpp recorder.cpp)
add_library(forcefree::daemon ALIAS ff_daemon)
target_include_directories(ff_daemon PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_daemon PUBLIC ff_model ff_rt ff_log Threads::Threads)
ff_set_warnings(ff_daemon)

add_executable(forcefreed main.cpp)
target_link_libraries(forcefreed PRIVATE ff_config)
ff_set_warnings(forcefreed)
install(TARGETS forcefreed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# ff_daemon_io: the cycle's DriveIo over the CANopen master (real drives or ffsim).
add_library(ff_daemon_io master_drive_io.cpp)
add_library(forcefree::daemon_io ALIAS ff_daemon_io)
target_link_libraries(ff_daemon_io PUBLIC ff_daemon ff_drivers)
ff_set_warnings(ff_daemon_io)
