# ff_rt: real-time primitives (thread setup, periodic clock, SPSC rings, histograms).
# Knows nothing of robots or buses.
add_library(ff_rt rt_thread.cpp)
add_library(forcefree::rt ALIAS ff_rt)
target_include_directories(ff_rt PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_rt PUBLIC Threads::Threads)
ff_set_warnings(ff_rt)
