# forcefreed: the daemon. For now only --config FILE --check (the cycle comes later).
add_executable(forcefreed main.cpp)
target_link_libraries(forcefreed PRIVATE ff_config)
ff_set_warnings(forcefreed)
install(TARGETS forcefreed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
