# Checks that FILE exists and holds at least MIN_BYTES bytes.
if(NOT EXISTS "${FILE}")
  message(FATAL_ERROR "${FILE} was not written")
endif()
file(SIZE "${FILE}" size)
if(size LESS ${MIN_BYTES})
  message(FATAL_ERROR "${FILE} has ${size} bytes, expected at least ${MIN_BYTES}")
endif()
