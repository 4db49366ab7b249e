# ff_lab: the model-independent core of the model lab (differentiation, statistics, least
# squares; log v1 I/O is ff_log in log/). It must not depend on model/ (the robot model): the ffmodel
# commands that join a model with a log live in a separate target.
add_library(ff_lab
  lab/differentiate.cpp
  lab/stats.cpp
  lab/least_squares.cpp
)
add_library(forcefree::lab ALIAS ff_lab)
target_include_directories(ff_lab PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_lab PUBLIC ff_log Eigen3::Eigen)
ff_set_warnings(ff_lab)
