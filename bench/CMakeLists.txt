# Google Benchmark programs (never tests). Each bench/*_bench.cpp becomes build/bin/<name>.
# Google Benchmark is used here alone, so found here. (VTK's rendering modules, which only
# raycast_bench links, are found by the top-level CMakeLists.txt when ECHO4D_BUILD_BENCH is ON:
# see the comment there for why they cannot be found here.)
find_package(benchmark REQUIRED)

file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE echo4d_cli echo4d_test_support benchmark::benchmark
                        echo4d_options)
endforeach()

# raycast_bench compares against VTK's vtkFixedPointVolumeRayCastMapper (issue 4's speed-against-
# error table), so it alone links VTK's rendering modules; autoinit registers the OpenGL2
# render-window and volume-mapper factories. Runs under xvfb-run (VTK renders through X11).
if(TARGET raycast_bench)
  target_link_libraries(raycast_bench PRIVATE VTK::RenderingCore VTK::RenderingVolume
                        VTK::RenderingVolumeOpenGL2 VTK::RenderingOpenGL2)
  vtk_module_autoinit(TARGETS raycast_bench MODULES VTK::RenderingOpenGL2
                      VTK::RenderingVolumeOpenGL2)
endif()
