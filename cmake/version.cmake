# Writes OUT from IN with FF_VERSION and `git describe --always --dirty` of SRC. Run at build
# time (the ff_version_header target) so the binaries name the commit they were built from;
# the header is rewritten only when its text changes, so nothing rebuilds without a reason.
# cmake -DSRC=... -DIN=... -DOUT=... -DFF_VERSION=... -P version.cmake
set(FF_GIT_DESCRIBE "unknown")
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} -C ${SRC} describe --always --dirty --tags
                  OUTPUT_VARIABLE _describe OUTPUT_STRIP_TRAILING_WHITESPACE
                  RESULT_VARIABLE _rc ERROR_QUIET)
  if(_rc EQUAL 0 AND _describe)
    set(FF_GIT_DESCRIBE "${_describe}")
  endif()
endif()
configure_file(${IN} ${OUT}.tmp @ONLY)
file(COPY_FILE ${OUT}.tmp ${OUT} ONLY_IF_DIFFERENT)
file(REMOVE ${OUT}.tmp)
