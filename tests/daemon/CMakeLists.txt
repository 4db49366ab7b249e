ff_add_test(daemon_modes_test SOURCES modes_test.cpp LIBS ff_model)
