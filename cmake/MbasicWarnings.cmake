# Warnings every target of the project is built with: -Wall -Wextra -Wpedantic, clean.
add_library(mbasic_warnings INTERFACE)
target_compile_options(mbasic_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow
  $<$<BOOL:${MBASIC_WERROR}>:-Werror>)
