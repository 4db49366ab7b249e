# ffctl: the teach-pendant client. Talks to forcefreed only through the socket protocol, so
# it links no daemon code: it shares daemon/pendant_protocol.hpp (header only) and nothing else.
find_package(nlohmann_json 3 REQUIRED)
add_executable(ffctl ffctl.cpp)
target_include_directories(ffctl PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(ffctl PRIVATE nlohmann_json::nlohmann_json)
ff_set_warnings(ffctl)
