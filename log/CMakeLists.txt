# ff_log: log format v1 (docs/design.md "Log format v1"), reader and writer. Shared by the
# recorder (daemon), the emulator and the model lab. No dependency on model/ or config/.
add_library(ff_log log_v1.cpp populate.cpp)
add_library(forcefree::log ALIAS ff_log)
target_include_directories(ff_log PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_log PUBLIC Threads::Threads)
ff_set_warnings(ff_log)
