cmake_minimum_required(VERSION 3.25)
project(forcefree VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the 1 kHz cycle and the benchmarks are meaningless in Debug.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(FF_WERROR "Treat warnings as errors (on in CI)" OFF)
option(FF_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
option(FF_BUILD_TESTS "Build the unit and process-level tests" ON)
option(FF_BUILD_BENCH "Build the benchmarks" ON)

include(GNUInstallDirs)
include(cmake/warnings.cmake)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(YAML REQUIRED IMPORTED_TARGET yaml-0.1)
find_package(Threads REQUIRED)

# One library target per component; dependencies run one way (DESIGN.md):
# model (pure) <- config <- drivers, rt <- daemon, tools; log (format v1) <- daemon, tools.
foreach(component model config log rt drivers daemon tools)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${component}/CMakeLists.txt)
    add_subdirectory(${component})
  endif()
endforeach()

if(FF_BUILD_TESTS OR FF_BUILD_BENCH)
  add_subdirectory(tests/support)
endif()
if(FF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
# Last: install rules and the Debian package see every target defined above.
include(cmake/install.cmake)
