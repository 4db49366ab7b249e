# ff_config: YAML (libyaml events) -> a positioned DOM -> schema-checked model descriptions.
# Not RT: everything here runs at configure time.
add_library(ff_config
  config_error.cpp
  effect_specs.cpp
  plant_loader.cpp
  robot_loader.cpp
  schema.cpp
  splice.cpp
  yaml_dom.cpp
)
add_library(forcefree::config ALIAS ff_config)
target_include_directories(ff_config PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(ff_config PUBLIC ff_model PRIVATE PkgConfig::YAML)
ff_set_warnings(ff_config)
