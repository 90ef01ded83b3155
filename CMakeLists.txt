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

include(cmake/Echo4dOptions.cmake)

# Third-party libraries (Debian 12 packages only). VTK modules are always named explicitly:
# without COMPONENTS, Debian's VTK pulls in its Qt5 modules, which must never meet Qt6.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Qt6 REQUIRED COMPONENTS Core Gui Widgets)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(OpenEXR REQUIRED)
find_package(ZLIB REQUIRED)
find_package(VTK REQUIRED COMPONENTS
  CommonCore CommonDataModel CommonExecutionModel IOXML IOImage IOLegacy ImagingCore
  RenderingCore RenderingVolume RenderingVolumeOpenGL2 RenderingOpenGL2)

add_subdirectory(render)
add_subdirectory(recon)
add_subdirectory(acquisition)
add_subdirectory(app)

if(ECHO4D_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ECHO4D_BUILD_BENCH)
  if(NOT ECHO4D_BUILD_TESTS)
    message(FATAL_ERROR "the benchmarks use the test fixtures (tests/support): ECHO4D_BUILD_TESTS=ON")
  endif()
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
