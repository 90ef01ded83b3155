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
  gtest_discover_tests(${name}_tests DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "ECHO4D_NO_PROGRESS=1")
endfunction()

# render: OpenEXR and OpenCV to read written images back independently of render/image_io;
# Qt6::Core to parse the JSON reference integrals, quadmath for __float128 references.
echo4d_test_suite(render echo4d_render OpenEXR::OpenEXR ${OpenCV_LIBS} Qt6::Core quadmath)
# recon: VTK to write .vti files independently of recon/grid/rect_volume, and (IOImage) to
# read the cylindrical NRRD files with vtkNrrdReader independently of recon/grid/nrrd_io.
echo4d_test_suite(recon echo4d_recon VTK::IOXML VTK::CommonDataModel VTK::IOImage)
echo4d_test_suite(acquisition echo4d_acquisition ${OpenCV_LIBS})
echo4d_test_suite(app echo4d_cli ${OpenCV_LIBS} VTK::IOXML VTK::CommonDataModel OpenEXR::OpenEXR)
