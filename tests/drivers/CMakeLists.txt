ff_add_test(test_bus SOURCES bus_suite.cpp LIBS forcefree::drivers LABELS drivers)
ff_add_test(test_canopen SOURCES canopen_test.cpp LIBS forcefree::drivers LABELS drivers)
ff_add_test(test_cia402 SOURCES cia402_test.cpp LIBS forcefree::drivers LABELS drivers)
ff_add_test(test_bus_load SOURCES bus_load_test.cpp LIBS forcefree::drivers LABELS drivers)
