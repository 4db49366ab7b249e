# Installation and the Debian package. Included at the END of the top-level CMakeLists.txt so
# that every target exists by now; a binary whose target is not (yet) built by this tree is
# skipped, so components written concurrently join the package by merely existing.
#
# Layout (prefix /usr, as in the .deb; systemd/README.md):
#   /usr/bin/{forcefreed,ffsim,ffctl,ffmodel}
#   /usr/share/forcefree/{robots,plants}/*.yaml    the shipped robot and plant files
#   ${FF_SYSTEMD_UNITDIR}/forcefreed.service       /lib/systemd/system on Debian 12
#   /usr/lib/sysusers.d/forcefree.conf, /usr/lib/tmpfiles.d/forcefree.conf
#   /etc/default/forcefree                          a conffile
#   /etc/forcefree/                                 empty: the operator's robot.yaml goes here
#   /usr/share/doc/forcefree/README.systemd.md
# The unit runs /usr/bin/forcefreed and reads /etc/default/forcefree: install with prefix
# /usr (the .deb, or `DESTDIR=ROOT cmake --install build --prefix /usr`). The unit and
# /etc/default destinations are absolute, so a plain `cmake --install` writes outside the
# prefix: use DESTDIR, or point FF_SYSTEMD_UNITDIR / FF_DEFAULTS_DIR elsewhere.

# Binaries.
set(FF_INSTALLED_PROGRAMS "")
foreach(program forcefreed ffsim ffctl ffmodel)
  if(TARGET ${program})
    install(TARGETS ${program} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    list(APPEND FF_INSTALLED_PROGRAMS ${program})
  endif()
endforeach()

# Man pages, generated from each program's --help and --version texts by help2man (Debian
# package help2man, scripts/install-deps) at build time, gzipped as Debian policy wants.
option(FF_BUILD_MAN "Generate man pages with help2man (needs the programs to run)" ON)
find_program(FF_HELP2MAN help2man)
find_program(FF_GZIP gzip)
set(_ff_man_forcefreed "1 kHz sensorless hand-guiding (direct teaching) daemon over CiA 402 / CAN")
set(_ff_man_ffsim "CiA 402 drive emulator and robot plant simulation on a CAN bus")
set(_ff_man_ffctl "teach-pendant client of forcefreed")
set(_ff_man_ffmodel "model lab: compare, diagnose and fit the robot model on logs")
if(FF_BUILD_MAN AND FF_HELP2MAN AND FF_GZIP AND NOT FF_BUILD_FUZZ AND NOT CMAKE_CROSSCOMPILING)
  set(_ff_mans "")
  foreach(program IN LISTS FF_INSTALLED_PROGRAMS)
    set(_man ${PROJECT_BINARY_DIR}/man/${program}.1)
    add_custom_command(OUTPUT ${_man}.gz
      COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/man
      COMMAND ${FF_HELP2MAN} --no-info --no-discard-stderr --section=1 "--name=${_ff_man_${program}}"
              --output=${_man} $<TARGET_FILE:${program}>
      COMMAND ${FF_GZIP} -9nf ${_man}
      DEPENDS ${program} COMMENT "man page ${program}.1 (help2man)" VERBATIM)
    list(APPEND _ff_mans ${_man}.gz)
  endforeach()
  add_custom_target(ff_man_pages ALL DEPENDS ${_ff_mans})
  install(FILES ${_ff_mans} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
elseif(FF_BUILD_MAN AND NOT FF_BUILD_FUZZ)
  message(STATUS "help2man or gzip not found: no man pages (scripts/install-deps build installs help2man)")
endif()

# Debian documentation: the copyright file (the Panda robot file is GPL-3.0 data) and the
# changelog, gzipped (Debian policy 12.7).
install(FILES ${PROJECT_SOURCE_DIR}/cmake/deb/copyright DESTINATION ${CMAKE_INSTALL_DOCDIR})
if(FF_GZIP)
  add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/changelog.gz
    COMMAND ${FF_GZIP} -9nc ${PROJECT_SOURCE_DIR}/cmake/deb/changelog > ${PROJECT_BINARY_DIR}/changelog.gz
    DEPENDS ${PROJECT_SOURCE_DIR}/cmake/deb/changelog COMMENT "changelog.gz")
  add_custom_target(ff_changelog ALL DEPENDS ${PROJECT_BINARY_DIR}/changelog.gz)
  install(FILES ${PROJECT_BINARY_DIR}/changelog.gz DESTINATION ${CMAKE_INSTALL_DOCDIR})
endif()

# Shipped robot and plant files: the operator copies one robot to /etc/forcefree/robot.yaml.
install(DIRECTORY ${PROJECT_SOURCE_DIR}/config/robots ${PROJECT_SOURCE_DIR}/config/plants
        DESTINATION ${CMAKE_INSTALL_DATADIR}/forcefree
        FILES_MATCHING PATTERN "*.yaml")

# systemd: the unit where this system's systemd looks for packaged units (pkg-config
# systemd's systemdsystemunitdir), else under the prefix.
set(_ff_unitdir "${CMAKE_INSTALL_PREFIX}/lib/systemd/system")
pkg_get_variable(_ff_pc_unitdir systemd systemdsystemunitdir)
if(_ff_pc_unitdir)
  set(_ff_unitdir "${_ff_pc_unitdir}")
endif()
set(FF_SYSTEMD_UNITDIR "${_ff_unitdir}" CACHE PATH "Where forcefreed.service is installed")
set(FF_DEFAULTS_DIR "/etc/default" CACHE PATH "Where the forcefree defaults file is installed")
install(FILES ${PROJECT_SOURCE_DIR}/systemd/forcefreed.service DESTINATION ${FF_SYSTEMD_UNITDIR})
# sysusers.d and tmpfiles.d read /usr/lib (not lib/<multiarch>: not CMAKE_INSTALL_LIBDIR).
install(FILES ${PROJECT_SOURCE_DIR}/systemd/forcefree.sysusers
        DESTINATION lib/sysusers.d RENAME forcefree.conf)
install(FILES ${PROJECT_SOURCE_DIR}/systemd/forcefree.tmpfiles
        DESTINATION lib/tmpfiles.d RENAME forcefree.conf)
install(FILES ${PROJECT_SOURCE_DIR}/systemd/forcefree.default
        DESTINATION ${FF_DEFAULTS_DIR} RENAME forcefree)
# The (empty) folder the operator copies robot.yaml into: owned by the package, so the
# postinst's `cp ... /etc/forcefree/robot.yaml` works before the service ever ran.
set(FF_CONFIG_DIR "/etc/forcefree" CACHE PATH "Where the operator puts robot.yaml")
install(DIRECTORY DESTINATION ${FF_CONFIG_DIR})
install(FILES ${PROJECT_SOURCE_DIR}/systemd/README.md
        DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME README.systemd.md)

# The install test: install into a DESTDIR, check every file is where the layout says, and
# let systemd's own tools check the installed unit, sysusers and tmpfiles files.
if(FF_BUILD_TESTS)
  add_test(NAME install_layout
           COMMAND ${CMAKE_COMMAND}
             -DBUILD_DIR=${PROJECT_BINARY_DIR}
             -DROOT=${PROJECT_BINARY_DIR}/install-test-root
             "-DPROGRAMS=${FF_INSTALLED_PROGRAMS}"
             -DBINDIR=${CMAKE_INSTALL_BINDIR}
             -DDATADIR=${CMAKE_INSTALL_DATADIR}
             -DDOCDIR=${CMAKE_INSTALL_DOCDIR}
             -DUNITDIR=${FF_SYSTEMD_UNITDIR}
             -DDEFAULTSDIR=${FF_DEFAULTS_DIR}
             -DCONFIGDIR=${FF_CONFIG_DIR}
             -P ${PROJECT_SOURCE_DIR}/tests/install/check_install.cmake)
  set_tests_properties(install_layout PROPERTIES LABELS install
                       SKIP_REGULAR_EXPRESSION "SKIPPED:")
endif()

# The Debian package: `cpack --config build/CPackConfig.cmake -G DEB` (systemd/README.md).
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME forcefree)
set(CPACK_PACKAGE_VENDOR forcefree)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "sensorless hand guiding (direct teaching) of industrial arms over CiA 402 / CAN")
set(CPACK_PACKAGE_DESCRIPTION
    "forcefreed, the 1 kHz real-time control daemon, with its systemd unit; ffsim, the drive
emulator; ffctl, the teach-pendant client; ffmodel, the model lab; the shipped robot and
plant files. The service is installed, never enabled or started.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "forcefree developers <forcefree@forcefree.dev>")
# Stripped binaries in the package (the build tree keeps its symbols).
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# Library dependencies from dpkg-shlibdeps (package dpkg-dev); systemd for the maintainer
# scripts (systemd-sysusers, systemd-tmpfiles) and the unit; procps for the unit's
# ExecReload=/bin/kill.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd, procps")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_SOURCE_DIR}/cmake/deb/conffiles
    ${PROJECT_SOURCE_DIR}/cmake/deb/postinst
    ${PROJECT_SOURCE_DIR}/cmake/deb/prerm
    ${PROJECT_SOURCE_DIR}/cmake/deb/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
