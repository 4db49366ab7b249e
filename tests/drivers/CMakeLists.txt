ff_add_test(test_bus SOURCES bus_suite.cpp LIBS forcefree::drivers LABELS drivers)
