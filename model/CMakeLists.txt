# ff_model: pure physics (no bus, no threads, no daemon). Everything the cycle calls is
# noexcept and allocation-free over fixed-maximum-size Eigen types.
add_library(ff_model
  effect_catalog.cpp
  effects.cpp
  robot_model.cpp
  kinematics.cpp
  rnea.cpp
  inertial_regressor.cpp
  compensation.cpp
  plant.cpp
  trajectory.cpp
  external_torque.cpp
  wrench.cpp
)
add_library(forcefree::model ALIAS ff_model)
target_include_directories(ff_model PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_model PUBLIC Eigen3::Eigen)
ff_set_warnings(ff_model)
# errno from libm is never read; lets the compiler inline and vectorise maths.
target_compile_options(ff_model PRIVATE -fno-math-errno)
