ff_add_test(test_config_yaml_dom SOURCES yaml_dom_test.cpp LIBS ff_config)
ff_add_test(test_config_schema SOURCES schema_test.cpp LIBS ff_config)
ff_add_test(test_config_robot_loader SOURCES robot_loader_test.cpp LIBS ff_config)
ff_add_test(test_config_splice SOURCES splice_test.cpp LIBS ff_config)
