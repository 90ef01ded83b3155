# Compile options shared by every echo4d target (never by third-party code).
#
# -Wpedantic -Wshadow -Wconversion: the tree is clean with them (issue 14); -Wconversion catches
# the silent narrowings (long -> double, double -> float) that matter in certified numerics.
# -ffp-contract=off: a fused multiply-add changes rounding, and the certified bounds in render/
# account for rounding operation by operation, so contraction would silently void them.
# -ffast-math is never used for the same reason.
add_library(echo4d_options INTERFACE)
target_compile_options(echo4d_options INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -ffp-contract=off -fno-fast-math)
# clang's -Wconversion also means -Wsign-conversion, which g++'s does not (for C++): the tree is
# kept clean for g++'s set, so the clang fuzz build (ECHO4D_FUZZ) asks for the same set.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  target_compile_options(echo4d_options INTERFACE -Wno-sign-conversion)
endif()
# -Werror only when asked (ECHO4D_WERROR, ON in every CMakePresets.json preset, i.e. for developers
# and CI); a plain configure warns but builds.
if(ECHO4D_WERROR)
  target_compile_options(echo4d_options INTERFACE -Werror)
endif()
target_include_directories(echo4d_options INTERFACE ${PROJECT_SOURCE_DIR})
target_compile_definitions(echo4d_options INTERFACE
  ECHO4D_VERSION="${PROJECT_VERSION}")
if(ECHO4D_SANITIZE)
  target_compile_options(echo4d_options INTERFACE
    -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(echo4d_options INTERFACE -fsanitize=address,undefined)
endif()
if(ECHO4D_FUZZ)
  # libFuzzer's coverage instrumentation on every echo4d library (the fuzz targets link the
  # fuzzer's main with -fsanitize=fuzzer), with the same sanitizers as the ASan build.
  target_compile_options(echo4d_options INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer)
  target_link_options(echo4d_options INTERFACE -fsanitize=address,undefined)
endif()
# OpenMP for the per-pixel and per-frame loops; results never depend on the thread count
# because every pixel is computed independently.
find_package(OpenMP REQUIRED)
target_link_libraries(echo4d_options INTERFACE OpenMP::OpenMP_CXX)
