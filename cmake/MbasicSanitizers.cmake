# MBASIC_SANITIZE: the whole tree under ASan + UBSan; the first report aborts the process,
# so a ctest run under it fails on any finding.
if(MBASIC_SANITIZE)
  set(_mbasic_san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_compile_options(${_mbasic_san})
  add_link_options(${_mbasic_san})
endif()

# MBASIC_FUZZ: every library built with libFuzzer's coverage instrumentation (the fuzz
# targets link -fsanitize=fuzzer), so the fuzzers see the edges of the code they drive, not
# only of their own entry points.
if(MBASIC_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
