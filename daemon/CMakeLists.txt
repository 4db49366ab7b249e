# forcefreed: the daemon. For now only --config FILE --check (the cycle comes later).
add_executable(forcefreed main.cpp)
target_link_libraries(forcefreed PRIVATE ff_config)
ff_set_warnings(forcefreed)
install(TARGETS forcefreed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# ff_notify: the sd_notify client (READY=1, STATUS=, WATCHDOG=1, STOPPING=1) for the
# systemd notifier thread; libsystemd from Debian's libsystemd-dev (scripts/install-deps).
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
add_library(ff_notify notify.cpp)
add_library(forcefree::notify ALIAS ff_notify)
target_include_directories(ff_notify PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_notify PRIVATE PkgConfig::LIBSYSTEMD)
ff_set_warnings(ff_notify)
