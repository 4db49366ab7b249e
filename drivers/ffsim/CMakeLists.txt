# ffsim: the vcan loopback emulator. The only part of drivers/ that joins the bus code with
# the plant simulation (model/) -- ff_drivers itself stays free of dynamics.
add_library(ff_ffsim emulated_drive.cpp emulator.cpp ctl.cpp)
target_include_directories(ff_ffsim PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_ffsim PUBLIC ff_drivers ff_model ff_config ff_log PRIVATE nlohmann_json::nlohmann_json)
ff_set_warnings(ff_ffsim)

add_executable(ffsim main.cpp)
target_link_libraries(ffsim PRIVATE ff_ffsim ff_rt)
ff_set_warnings(ffsim)
