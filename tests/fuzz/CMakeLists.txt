# tests/fuzz: one fuzz target per loader and per JSON Lines command (docs/fuzzing.md).
#
# Built two ways from the same sources:
# - ECHO4D_FUZZ=ON (the `fuzz` preset, clang): libFuzzer binaries, every echo4d library
#   instrumented for coverage with ASan + UBSan; scripts/fuzz.sh runs them.
# - otherwise (g++, the Release and ASan builds): each target linked with replay_main.cpp, and
#   CTest replays tests/data/fuzz/<target>/ (seeds and every input a fuzzing run found) through
#   it, so a crash once found stays fixed in every build.
set(ECHO4D_FUZZ_TARGETS nrrd_fields nrrd_coverage vti manifest probe ekg study integrate ray
    CACHE INTERNAL "the fuzz targets (tests/fuzz/fuzz_<name>.cpp)")

add_library(echo4d_fuzz_support STATIC fuzz_support.cpp fuzz_commands.cpp)
target_link_libraries(echo4d_fuzz_support PUBLIC echo4d_cli echo4d_options)
target_compile_definitions(echo4d_fuzz_support PRIVATE ECHO4D_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

foreach(target ${ECHO4D_FUZZ_TARGETS})
  if(ECHO4D_FUZZ)
    add_executable(fuzz_${target} fuzz_${target}.cpp)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${target} fuzz_${target}.cpp replay_main.cpp)
    add_test(NAME fuzz_corpus.${target}
             COMMAND fuzz_${target} ${PROJECT_SOURCE_DIR}/tests/data/fuzz/${target})
    set_tests_properties(fuzz_corpus.${target} PROPERTIES ENVIRONMENT "ECHO4D_NO_PROGRESS=1")
  endif()
  target_link_libraries(fuzz_${target} PRIVATE echo4d_fuzz_support)
endforeach()

if(NOT ECHO4D_FUZZ)
  add_executable(make_fuzz_seeds make_seeds.cpp)
  target_link_libraries(make_fuzz_seeds PRIVATE echo4d_fuzz_support)
endif()
