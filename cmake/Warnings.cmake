# Warnings come from one INTERFACE target that every photorig target links PRIVATE;
# there are no global compile flags.
add_library(photorig_warnings INTERFACE)
target_compile_options(photorig_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor -Wno-missing-field-initializers
  # GCC 12 reports false positives inside libstdc++ string code at -O2/-O3
  # (GCC bugs 105329, 105651); they are not in our code.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict -Wno-stringop-overflow -Wno-array-bounds>
  $<$<BOOL:${PHOTORIG_WERROR}>:-Werror>)
