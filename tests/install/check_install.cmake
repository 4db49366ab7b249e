# install_layout test (label install): install the build into a DESTDIR with prefix /usr, as
# the .deb does, and check the result. Run by CTest with -DBUILD_DIR -DROOT -DPROGRAMS
# -DBINDIR -DDATADIR -DDOCDIR -DUNITDIR -DDEFAULTSDIR -DCONFIGDIR (cmake/install.cmake).
# systemd's own checks run when its tools are present, else the test reports SKIPPED.
cmake_minimum_required(VERSION 3.25)  # policies for -P scripts (IN_LIST)
file(REMOVE_RECURSE ${ROOT})
execute_process(COMMAND ${CMAKE_COMMAND} -E env DESTDIR=${ROOT}
                        ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix /usr
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc}):\n${out}${err}")
endif()

set(expected
    usr/${DATADIR}/forcefree/robots/industrial-6kg-1400mm.yaml
    usr/${DATADIR}/forcefree/robots/franka-panda.yaml
    usr/${DATADIR}/forcefree/plants/demo.yaml
    ${UNITDIR}/forcefreed.service
    usr/lib/sysusers.d/forcefree.conf
    usr/lib/tmpfiles.d/forcefree.conf
    ${DEFAULTSDIR}/forcefree
    usr/${DOCDIR}/README.systemd.md)
foreach(program IN LISTS PROGRAMS)
  list(APPEND expected usr/${BINDIR}/${program})
endforeach()
set(missing "")
foreach(f IN LISTS expected)
  string(REGEX REPLACE "^/+" "" f "${f}")
  if(NOT EXISTS ${ROOT}/${f})
    list(APPEND missing ${f})
  endif()
endforeach()
if(missing)
  file(GLOB_RECURSE have RELATIVE ${ROOT} ${ROOT}/*)
  list(JOIN have "\n  " have)
  message(FATAL_ERROR "not installed: ${missing}\ninstalled:\n  ${have}")
endif()
foreach(program IN LISTS PROGRAMS)
  # find_program finds executable files only (if(IS_EXECUTABLE) needs CMake 3.29).
  find_program(exe NAMES ${program} PATHS ${ROOT}/usr/${BINDIR} NO_DEFAULT_PATH NO_CACHE)
  if(NOT exe)
    message(FATAL_ERROR "usr/${BINDIR}/${program} is not executable")
  endif()
endforeach()
# Only YAML files are shipped from config/ (no stray sources or READMEs).
file(GLOB_RECURSE shipped RELATIVE ${ROOT}/usr/${DATADIR}/forcefree ${ROOT}/usr/${DATADIR}/forcefree/*)
foreach(f IN LISTS shipped)
  if(NOT f MATCHES "^(robots|plants)/[^/]+\\.yaml$")
    message(FATAL_ERROR "unexpected file in usr/${DATADIR}/forcefree: ${f}")
  endif()
endforeach()
string(REGEX REPLACE "^/+" "" configdir "${CONFIGDIR}")
if(NOT IS_DIRECTORY ${ROOT}/${configdir})
  message(FATAL_ERROR "folder ${configdir} (for the operator's robot.yaml) not installed")
endif()
file(GLOB preset ${ROOT}/${configdir}/*)
if(preset)
  message(FATAL_ERROR "${configdir} must be empty (the operator picks the robot): ${preset}")
endif()
list(LENGTH expected n)
message(STATUS "installed: ${n} files where expected (programs: ${PROGRAMS})")

find_program(ANALYZE systemd-analyze)
find_program(SYSUSERS systemd-sysusers)
find_program(TMPFILES systemd-tmpfiles)
if(NOT ANALYZE OR NOT SYSUSERS OR NOT TMPFILES)
  message("SKIPPED: systemd-analyze/systemd-sysusers/systemd-tmpfiles not found "
          "(apt-get install systemd): the installed unit was not verified")
  return()
endif()

# sysusers first: the unit's User=forcefree then exists inside ROOT.
execute_process(COMMAND ${SYSUSERS} --root=${ROOT} RESULT_VARIABLE rc ERROR_VARIABLE err)
file(STRINGS ${ROOT}/etc/passwd passwd REGEX "^forcefree:")
if(NOT rc EQUAL 0 OR NOT passwd)
  message(FATAL_ERROR "systemd-sysusers --root did not create user forcefree (${rc}): ${err}")
endif()
execute_process(COMMAND ${TMPFILES} --root=${ROOT} --create forcefree.conf
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT IS_DIRECTORY ${ROOT}/var/lib/forcefree/logs OR NOT IS_DIRECTORY ${ROOT}/var/lib/forcefree/waypoints)
  message(FATAL_ERROR "systemd-tmpfiles --root --create failed (${rc}): ${err}")
endif()

# verify checks that ExecStart's binary exists and is executable, and builds the start job
# against the host's units (sysinit.target, ...), which ROOT lacks: verify a copy of the
# installed unit whose ExecStart points at the binary installed in ROOT.
if(NOT "forcefreed" IN_LIST PROGRAMS)
  message("SKIPPED: no forcefreed target in this tree: the installed unit was not verified")
  return()
endif()
file(READ ${ROOT}/${UNITDIR}/forcefreed.service text)
string(REPLACE "/usr/bin/forcefreed" "${ROOT}/usr/bin/forcefreed" text "${text}")
set(unit ${ROOT}/verify/forcefreed.service)
file(WRITE ${unit} "${text}")
execute_process(COMMAND ${ANALYZE} verify ${unit}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT "${out}${err}" STREQUAL "")
  message(FATAL_ERROR "systemd-analyze verify on the installed unit (${rc}):\n${out}${err}")
endif()
# Exposure must stay at or below 3.0 (systemd-analyze's threshold is in tenths).
execute_process(COMMAND ${ANALYZE} security --offline=yes --threshold=30 ${unit}
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(REGEX MATCH "Overall exposure level for [^:]*: [0-9.]+" exposure "${out}")
if(NOT rc EQUAL 0 OR NOT exposure)
  message(FATAL_ERROR "systemd-analyze security: exposure above 3.0 (${rc}):\n${out}${err}")
endif()
message(STATUS "systemd-analyze verify: clean; ${exposure}")
