# Runs CMD with ARGS (a ;-list) and checks its exit code is EXPECT_EXIT and that its stderr
# contains EXPECT_STDERR (its stdout EXPECT_STDOUT). Used for "bad input exits non-zero with a clear message" tests.
execute_process(COMMAND ${CMD} ${ARGS} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc STREQUAL "${EXPECT_EXIT}")
  message(FATAL_ERROR "${CMD} ${ARGS}: exit ${rc}, expected ${EXPECT_EXIT}\nstdout: ${out}\nstderr: ${err}")
endif()
if(DEFINED EXPECT_STDERR AND NOT err MATCHES "${EXPECT_STDERR}")
  message(FATAL_ERROR "${CMD} ${ARGS}: stderr lacks '${EXPECT_STDERR}'\nstderr: ${err}")
endif()
if(DEFINED EXPECT_STDOUT AND NOT out MATCHES "${EXPECT_STDOUT}")
  message(FATAL_ERROR "${CMD} ${ARGS}: stdout lacks '${EXPECT_STDOUT}'\nstdout: ${out}")
endif()
