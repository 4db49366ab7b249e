# ff_lab: the model-independent core of the model lab (log v1 I/O, differentiation,
# statistics, least squares). It must not depend on model/ (the robot model): the ffmodel
# commands that join a model with a log live in a separate target.
add_library(ff_lab
  lab/log_v1.cpp
  lab/differentiate.cpp
  lab/stats.cpp
  lab/least_squares.cpp
)
add_library(forcefree::lab ALIAS ff_lab)
target_include_directories(ff_lab PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_lab PUBLIC Eigen3::Eigen)
ff_set_warnings(ff_lab)
