# ff_daemon: the cycle, modes and the non-RT services of forcefreed (library, so unit tests
# and the process share it); forcefreed: the executable.
add_library(ff_daemon cycle.cpp)
add_library(forcefree::daemon ALIAS ff_daemon)
target_include_directories(ff_daemon PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_daemon PUBLIC ff_model ff_rt)
ff_set_warnings(ff_daemon)

# ff_pendant: the teach-pendant socket server (daemon/pendant_protocol.hpp), non-RT; JSON
# stays out of ff_daemon (the cycle's library).
find_package(nlohmann_json 3 REQUIRED)
add_library(ff_pendant pendant_server.cpp)
add_library(forcefree::pendant ALIAS ff_pendant)
target_link_libraries(ff_pendant PUBLIC ff_daemon Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(ff_pendant PRIVATE FF_VERSION="${PROJECT_VERSION}")
ff_set_warnings(ff_pendant)

add_executable(forcefreed main.cpp)
target_link_libraries(forcefreed PRIVATE ff_config)
ff_set_warnings(forcefreed)
install(TARGETS forcefreed RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
