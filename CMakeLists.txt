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
option(FF_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang only; scripts/fuzz)" OFF)

include(GNUInstallDirs)
include(cmake/warnings.cmake)

# Fuzzing: every first-party target gets libFuzzer's coverage hooks and ASan + UBSan (UB
# aborts, so libFuzzer sees it as a crash); fuzz/ links the fuzzer's main.
if(FF_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FF_BUILD_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(YAML REQUIRED IMPORTED_TARGET yaml-0.1)
find_package(Threads REQUIRED)

# forcefree/version.hpp (ff::kVersionText) for every binary's --version: project version plus
# git describe, regenerated at each build (cmake/version.cmake).
set(FF_VERSION_HEADER ${PROJECT_BINARY_DIR}/generated/forcefree/version.hpp)
add_custom_target(ff_version_header
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DIN=${PROJECT_SOURCE_DIR}/cmake/version.hpp.in
          -DOUT=${FF_VERSION_HEADER} -DFF_VERSION=${PROJECT_VERSION} -P ${PROJECT_SOURCE_DIR}/cmake/version.cmake
  BYPRODUCTS ${FF_VERSION_HEADER}
  COMMENT "forcefree/version.hpp (git describe)" VERBATIM)
add_library(ff_version INTERFACE)
target_include_directories(ff_version INTERFACE $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>)
add_dependencies(ff_version ff_version_header)

# One library target per component; dependencies run one way (docs/design.md):
# model (pure) <- config <- drivers, rt <- daemon, tools; log (format v1) <- daemon, tools.
foreach(component model config log rt drivers daemon tools)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${component}/CMakeLists.txt)
    add_subdirectory(${component})
  endif()
endforeach()

# The demo's target set: what ./scripts/demo runs, and all it builds (`--target ff_demo`). It
# must build on a machine with only `scripts/install-deps build` (no GTest, benchmark, KDL):
# the check below walks each target's link closure and fails the configure if anything outside
# the build packages' CMake packages (or a test-support target) is linked.
set(FF_DEMO_TARGETS forcefreed ffsim ffctl ffmodel)
set(FF_BUILD_PACKAGE_TARGETS Eigen3::Eigen nlohmann_json::nlohmann_json PkgConfig::YAML PkgConfig::LIBSYSTEMD
    Threads::Threads)
set(FF_SYSTEM_LIBS m dl rt pthread atomic)
function(ff_check_link_closure root target)
  get_property(seen GLOBAL PROPERTY FF_DEMO_SEEN)
  if(target IN_LIST seen)
    return()
  endif()
  set_property(GLOBAL APPEND PROPERTY FF_DEMO_SEEN ${target})
  get_target_property(imported ${target} IMPORTED)
  if(imported)
    if(NOT target IN_LIST FF_BUILD_PACKAGE_TARGETS)
      message(FATAL_ERROR "demo target ${root} links ${target}, which is not from scripts/install-deps build's "
                          "packages (${FF_BUILD_PACKAGE_TARGETS}): the demo would not build on a fresh machine")
    endif()
    return()
  endif()
  if(target MATCHES "^ff_(kdl_reference|alloc_counter)$")
    message(FATAL_ERROR "demo target ${root} links the test-support target ${target}")
  endif()
  get_target_property(type ${target} TYPE)
  set(props INTERFACE_LINK_LIBRARIES)
  if(NOT type STREQUAL "INTERFACE_LIBRARY")
    list(APPEND props LINK_LIBRARIES)
  endif()
  foreach(prop ${props})
    get_target_property(libs ${target} ${prop})
    if(NOT libs)
      continue()
    endif()
    foreach(lib ${libs})
      string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" lib "${lib}")
      if(lib MATCHES "^\\$<" OR lib MATCHES "^-")
        continue()  # generator expressions and flags: nothing a package provides
      elseif(lib IN_LIST FF_BUILD_PACKAGE_TARGETS)
        continue()  # imported in a subdirectory's scope (PkgConfig::LIBSYSTEMD), allowed
      elseif(TARGET ${lib})
        ff_check_link_closure(${root} ${lib})
      elseif(NOT lib IN_LIST FF_SYSTEM_LIBS)
        message(FATAL_ERROR "demo target ${root} links '${lib}' (via ${target}), not a target of the build packages")
      endif()
    endforeach()
  endforeach()
endfunction()
add_custom_target(ff_demo)
foreach(t ${FF_DEMO_TARGETS})
  if(TARGET ${t})
    add_dependencies(ff_demo ${t})
    set_property(GLOBAL PROPERTY FF_DEMO_SEEN "")
    ff_check_link_closure(${t} ${t})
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
# Every binary's --version reads forcefree/version.hpp.
foreach(program forcefreed ffsim ffctl ffmodel)
  if(TARGET ${program})
    target_link_libraries(${program} PRIVATE ff_version)
  endif()
endforeach()
if(FF_BUILD_FUZZ OR FF_BUILD_TESTS)
  add_subdirectory(fuzz)  # the fuzzers (FF_BUILD_FUZZ) and their replay tests (FF_BUILD_TESTS)
endif()
# Last: install rules and the Debian package see every target defined above.
include(cmake/install.cmake)
