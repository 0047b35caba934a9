# MBASIC_SANITIZE: the whole tree under ASan + UBSan; the first report aborts the process,
# so a ctest run under it fails on any finding.
if(MBASIC_SANITIZE)
  set(_mbasic_san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_compile_options(${_mbasic_san})
  add_link_options(${_mbasic_san})
endif()
