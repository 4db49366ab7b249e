ff_add_test(rt_test SOURCES rt_test.cpp LIBS ff_rt SERIAL)
