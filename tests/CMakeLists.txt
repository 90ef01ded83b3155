# GoogleTest suites, one executable per module, each test registered with CTest.
find_package(GTest REQUIRED)
include(GoogleTest)

# Test fixtures shared by the suites and the benchmarks (synthetic volumes and AEB scenes):
# never part of the product's libraries.
file(GLOB ECHO4D_TEST_SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cpp)
add_library(echo4d_test_support STATIC ${ECHO4D_TEST_SUPPORT_SOURCES})
target_link_libraries(echo4d_test_support PUBLIC echo4d_recon)

# Each suite gets the source tree (for tests/data and sample_data); the app suite also gets the
# built echo4d binary (for the command-line contract tests).
function(echo4d_test_suite name)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  add_executable(${name}_tests ${sources})
  target_link_libraries(${name}_tests PRIVATE ${ARGN} echo4d_test_support GTest::gtest GTest::gtest_main echo4d_options)
  target_compile_definitions(${name}_tests PRIVATE
    ECHO4D_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(name STREQUAL "app")
    # Only the command-line suite needs the binary; the library suites build without it.
    target_compile_definitions(${name}_tests PRIVATE ECHO4D_BINARY="$<TARGET_FILE:echo4d>")
    add_dependencies(${name}_tests echo4d)
  endif()
  # The tests named in ECHO4D_SLOW_TESTS_<suite> (below) get the CTest label `slow`, which the
  # ASan run of scripts/test.sh leaves out (`-LE slow`); the Release run and CI run them all.
  # They are registered by a second discovery with the complementary --gtest_filter. (One label
  # only: gtest_discover_tests flattens a list value in PROPERTIES, so "suite;slow" would break.)
  set(slow "${ECHO4D_SLOW_TESTS_${name}}")
  if(slow)
    list(JOIN slow ":" slow_filter)
    gtest_discover_tests(${name}_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-${slow_filter}"
      PROPERTIES ENVIRONMENT "ECHO4D_NO_PROGRESS=1")
    gtest_discover_tests(${name}_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "${slow_filter}"
      PROPERTIES ENVIRONMENT "ECHO4D_NO_PROGRESS=1" LABELS slow)
  else()
    gtest_discover_tests(${name}_tests DISCOVERY_TIMEOUT 60
      PROPERTIES ENVIRONMENT "ECHO4D_NO_PROGRESS=1")
  endif()
endfunction()

# The slow tests, by suite (gtest names, Suite.Test; `*` patterns allowed): over 5 s each in the
# Release build on the 2-core machine under `ctest -j2`, in every measurement (issue 14: 35 s and
# 7 s on a loaded machine, 17 s and 5 s on a quieter one).
set(ECHO4D_SLOW_TESTS_render Rules.AbsoluteErrorOfAnApproximatedFieldIsEnclosed)
set(ECHO4D_SLOW_TESTS_app CompareCli.BadPhaseOrConflictingOptionsExitTwoAndWriteNothing
    InterruptCli.*)

# render: OpenEXR and OpenCV to read written images back independently of render/image_io;
# Qt6::Core to parse the JSON reference integrals, quadmath for __float128 references.
echo4d_test_suite(render echo4d_render OpenEXR::OpenEXR ${OpenCV_LIBS} Qt6::Core quadmath)
# recon: VTK to write .vti files independently of recon/grid/rect_volume, and (IOImage) to
# read the cylindrical NRRD files with vtkNrrdReader independently of recon/grid/nrrd_io.
echo4d_test_suite(recon echo4d_recon VTK::IOXML VTK::CommonDataModel VTK::IOImage)
echo4d_test_suite(acquisition echo4d_acquisition ${OpenCV_LIBS})
echo4d_test_suite(app echo4d_cli ${OpenCV_LIBS} VTK::IOXML VTK::CommonDataModel OpenEXR::OpenEXR)

# workstation: Qt Test suites (QTest, QSignalSpy), one executable per file. The models and
# controllers run on the offscreen platform; gui_test drives the real window on the X server
# scripts/test.sh starts (xvfb-run), so it is not given QT_QPA_PLATFORM.
find_package(Qt6 REQUIRED COMPONENTS Test)
set(ECHO4D_SLOW_WORKSTATION_TESTS cut_away_test command_line_test)
file(GLOB ECHO4D_WORKSTATION_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/workstation/*_test.cpp)
foreach(source ${ECHO4D_WORKSTATION_TESTS})
  get_filename_component(name ${source} NAME_WE)
  add_executable(workstation_${name} ${source})
  set_target_properties(workstation_${name} PROPERTIES AUTOMOC ON)
  target_link_libraries(workstation_${name} PRIVATE echo4d_workstation echo4d_test_support Qt6::Test
    echo4d_options)
  target_compile_definitions(workstation_${name} PRIVATE ECHO4D_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    ECHO4D_WORKSTATION_BINARY="$<TARGET_FILE:echo4d-workstation>")
  add_dependencies(workstation_${name} echo4d-workstation)
  add_test(NAME workstation.${name} COMMAND workstation_${name})
  set(environment "ECHO4D_NO_PROGRESS=1")
  if(NOT name STREQUAL "gui_test")
    list(APPEND environment "QT_QPA_PLATFORM=offscreen")
  endif()
  set_tests_properties(workstation.${name} PROPERTIES ENVIRONMENT "${environment}" TIMEOUT 600)
  # The window suites that render certified panels many times take about a minute each under
  # ASan (measured in a fresh-clone .ci/run: 58 s and 55 s of a 4.5-minute ASan pass): `slow`
  # keeps them to the Release pass, where they take a few seconds.
  if(name IN_LIST ECHO4D_SLOW_WORKSTATION_TESTS)
    set_tests_properties(workstation.${name} PROPERTIES LABELS slow)
  endif()
endforeach()

# The one-way module order of docs/architecture.md, on every #include of the libraries.
add_test(NAME module_order COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check_module_order.sh)

# The fuzz targets' corpora, replayed by g++-built drivers (tests/fuzz/CMakeLists.txt).
add_subdirectory(fuzz)
