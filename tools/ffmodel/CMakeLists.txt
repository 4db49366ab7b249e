# ff_lab: the model-independent core of the model lab (differentiation, statistics, least
# squares; log v1 I/O is ff_log in log/). It must not depend on model/ (the robot model): the ffmodel
# commands that join a model with a log live in a separate target.
add_library(ff_lab
  lab/differentiate.cpp
  lab/stats.cpp
  lab/least_squares.cpp
  lab/static_holds.cpp
  lab/student_t.cpp
)
add_library(forcefree::lab ALIAS ff_lab)
target_include_directories(ff_lab PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_lab PUBLIC ff_log Eigen3::Eigen Threads::Threads)
ff_set_warnings(ff_lab)

# ff_modellab: the ffmodel commands' engine joining a robot model with a log (prediction,
# scoring, candidate fits, config splicing). Used by the ffmodel executable and the lab tests.
add_library(ff_modellab
  cli.cpp
  engine.cpp
  lab/predict.cpp
  lab/compare.cpp
  lab/candidates.cpp
  lab/plausibility.cpp
  lab/diagnose.cpp
  lab/add.cpp
  lab/fit.cpp
  lab/external_score.cpp
  config_write.cpp
  output.cpp
  cmd_model.cpp
  cmd_dynamics.cpp
  cmd_compare.cpp
  cmd_diagnose.cpp
  cmd_add.cpp
  cmd_identify.cpp
  lab/rigid_body.cpp
  lab/convex_fit.cpp
  cmd_report.cpp
  cmd_fit.cpp
  kt_calibration.cpp
)
target_link_libraries(ff_modellab PUBLIC ff_lab ff_model ff_config nlohmann_json::nlohmann_json)
ff_set_warnings(ff_modellab)

add_executable(ffmodel main.cpp)
target_link_libraries(ffmodel PRIVATE ff_modellab)
ff_set_warnings(ffmodel)
