cmake_minimum_required(VERSION 3.25)
project(echo4d VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "4D cardiac ultrasound workstation with controlled-precision volume rendering")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ECHO4D_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(ECHO4D_BUILD_TESTS "Build the GoogleTest suites" ON)
option(ECHO4D_BUILD_BENCH "Build the Google Benchmark programs" ON)
# The libFuzzer targets of tests/fuzz (clang only: the `fuzz` preset, scripts/fuzz.sh). A fuzz
# build instruments every echo4d library and builds the fuzz targets only: no suites, benchmarks
# or workstation.
option(ECHO4D_FUZZ "Build the libFuzzer targets (tests/fuzz) with clang, and nothing else" OFF)
# Warnings as errors: for developers and CI (the CMakePresets.json presets, hence scripts/build.sh,
# scripts/test.sh and .ci/run, turn it ON). OFF for a plain `cmake -S . -B build`, so a newer
# compiler's new warnings never stop a user's build.
option(ECHO4D_WERROR "Treat compiler warnings as errors (developers and CI)" OFF)

include(cmake/Echo4dOptions.cmake)

# Third-party libraries (Debian 12 packages only). Each is found where it is used: a package only
# one folder needs is found in that folder's CMakeLists.txt (ZLIB in recon/, Google Benchmark and
# VTK's rendering modules in bench/, GoogleTest in tests/); the ones below are used by several
# folders and so are found here, where every folder sees their imported targets.
#   Eigen3: render/, recon/, acquisition/ and tests/ (in public headers: vectors and matrices).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
#   Qt6 Core: acquisition/ (probe and study JSON), app/ (command line), tests/ (JSON references).
find_package(Qt6 REQUIRED COMPONENTS Core)
#   OpenCV: render/ (PNG, montage), acquisition/ (frame sources), app/, tests/ (image read-back).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
#   OpenEXR: render/ (image_io) and the render and app suites in tests/ (EXR read-back).
find_package(OpenEXR REQUIRED)
#   VTK data and XML/image I/O: recon/grid (.vti, NRRD), acquisition/ (ParaView export), tests/.
# VTK modules are always named explicitly: without COMPONENTS, Debian's VTK pulls in its Qt5
# modules, which must never meet Qt6. The rendering modules are linked by bench/raycast_bench
# alone, but they are requested here, and only when the benchmarks are built: the first
# find_package(VTK) defines every VTK imported target in this directory, so the packages the
# rendering modules link (X11, OpenGL, GLEW) must be found in this same directory too.
set(ECHO4D_VTK_COMPONENTS CommonCore CommonDataModel IOCore IOXML IOImage)
if(ECHO4D_BUILD_BENCH)
  list(APPEND ECHO4D_VTK_COMPONENTS
    RenderingCore RenderingVolume RenderingVolumeOpenGL2 RenderingOpenGL2)
endif()
find_package(VTK REQUIRED COMPONENTS ${ECHO4D_VTK_COMPONENTS})

add_subdirectory(render)
add_subdirectory(recon)
add_subdirectory(acquisition)
add_subdirectory(app)

if(ECHO4D_FUZZ)
  if(ECHO4D_BUILD_TESTS OR ECHO4D_BUILD_BENCH OR NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "ECHO4D_FUZZ needs clang and ECHO4D_BUILD_TESTS=OFF, ECHO4D_BUILD_BENCH=OFF "
                        "(the `fuzz` preset sets them)")
  endif()
  add_subdirectory(tests/fuzz)
endif()
if(ECHO4D_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ECHO4D_BUILD_BENCH)
  if(NOT ECHO4D_BUILD_TESTS)
    message(FATAL_ERROR "the benchmarks use the test fixtures (tests/support): ECHO4D_BUILD_TESTS=ON")
  endif()
  add_subdirectory(bench)
endif()
