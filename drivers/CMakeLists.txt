# ff_drivers: CAN buses (socketcan, sim), capture, CANopen (CiA 301) and CiA 402 protocol,
# bus-load budget and the cyclic master. Knows no dynamics: no model/Eigen dependency.
add_library(ff_drivers
  can_bus.cpp
  sim_bus.cpp
  socketcan_bus.cpp
  bus_load.cpp
  master.cpp
  capture.cpp
)
add_library(forcefree::drivers ALIAS ff_drivers)
target_include_directories(ff_drivers PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_drivers PUBLIC ff_rt Threads::Threads PRIVATE rt)
ff_set_warnings(ff_drivers)
add_subdirectory(ffsim)
