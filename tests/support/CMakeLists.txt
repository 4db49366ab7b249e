# Test and benchmark support: the allocation counter and the KDL reference chain.
find_package(orocos_kdl QUIET)
if(orocos_kdl_FOUND)
  set(FF_KDL_LIBS ${orocos_kdl_LIBRARIES})
  set(FF_KDL_INCLUDES ${orocos_kdl_INCLUDE_DIRS})
else()
  pkg_check_modules(KDL REQUIRED IMPORTED_TARGET orocos-kdl)
  set(FF_KDL_LIBS PkgConfig::KDL)
endif()

add_library(ff_kdl_reference STATIC kdl_chain.cpp)
target_include_directories(ff_kdl_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(ff_kdl_reference SYSTEM PUBLIC ${FF_KDL_INCLUDES})
target_link_libraries(ff_kdl_reference PUBLIC ff_model ${FF_KDL_LIBS})
ff_set_warnings(ff_kdl_reference)

# An OBJECT library so the replacement allocator definitions always link in.
add_library(ff_alloc_counter OBJECT alloc_counter.cpp)
target_include_directories(ff_alloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
ff_set_warnings(ff_alloc_counter)
