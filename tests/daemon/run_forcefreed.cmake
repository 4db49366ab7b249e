# Runs forcefreed with ARGS ("|"-separated) and checks its exit code and output.
#   -DEXE=... -DARGS=a|b|c -DEXPECT_RC=N [-DEXPECT_STDERR=regex] [-DEXPECT_STDOUT=regex]
string(REPLACE "|" ";" ARGS "${ARGS}")
execute_process(COMMAND ${EXE} ${ARGS} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL EXPECT_RC)
  message(FATAL_ERROR "forcefreed ${ARGS}: exit ${rc}, expected ${EXPECT_RC}\nstdout: ${out}\nstderr: ${err}")
endif()
if(DEFINED EXPECT_STDERR AND NOT err MATCHES "${EXPECT_STDERR}")
  message(FATAL_ERROR "forcefreed ${ARGS}: stderr does not match '${EXPECT_STDERR}':\n${err}")
endif()
if(DEFINED EXPECT_STDOUT AND NOT out MATCHES "${EXPECT_STDOUT}")
  message(FATAL_ERROR "forcefreed ${ARGS}: stdout does not match '${EXPECT_STDOUT}':\n${out}")
endif()
