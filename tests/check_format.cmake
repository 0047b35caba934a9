# ctest's code_format: every C++ file of the project as .clang-format would write it.
file(GLOB_RECURSE sources RELATIVE ${SOURCE_DIR}
     ${SOURCE_DIR}/common/*.[ch]pp ${SOURCE_DIR}/protocol/*.[ch]pp ${SOURCE_DIR}/protocol/*.h
     ${SOURCE_DIR}/encoder/*.[ch]pp ${SOURCE_DIR}/decoder/*.[ch]pp ${SOURCE_DIR}/decoder/*.h ${SOURCE_DIR}/tests/*.[ch]pp)
execute_process(COMMAND ${CLANG_FORMAT} --dry-run --Werror ${sources} WORKING_DIRECTORY ${SOURCE_DIR}
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "not in .clang-format's style (clang-format -i FILE):\n${err}")
endif()
list(LENGTH sources n)
message(STATUS "${n} files in .clang-format's style")
