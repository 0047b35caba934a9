# MBASIC_SANITIZE: the whole tree under ASan + UBSan; the first report aborts the process,
# so a ctest run under it fails on any finding.
# MBASIC_UBSAN_SKIP: UBSan checks left out. The default, null and alignment, are most of
# UBSan's compile time (decoder/src/pose.cpp under gcc 12: 56-61 s with every check, 41 s
# without these two, 37 s with ASan alone) and the least of its findings here: ASan reports
# a null dereference itself, and x86 loads misaligned data. The fuzzers (./mbasic.sh fuzz and
# the test pass's bounded run, clang) set it empty: the parsers get every check.
set(MBASIC_UBSAN_SKIP "null,alignment" CACHE STRING "UBSan checks left out of MBASIC_SANITIZE (empty: none)")
if(MBASIC_SANITIZE)
  set(_mbasic_san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  if(MBASIC_UBSAN_SKIP)
    list(APPEND _mbasic_san -fno-sanitize=${MBASIC_UBSAN_SKIP})
  endif()
  add_compile_options(${_mbasic_san})
  add_link_options(${_mbasic_san})
endif()

# MBASIC_FUZZ: every library built with libFuzzer's coverage instrumentation (the fuzz
# targets link -fsanitize=fuzzer), so the fuzzers see the edges of the code they drive, not
# only of their own entry points.
if(MBASIC_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
