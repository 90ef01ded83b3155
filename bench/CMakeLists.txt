# Google Benchmark programs (never tests). Each bench/*_bench.cpp becomes build/bin/<name>.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE echo4d_cli benchmark::benchmark echo4d_options)
endforeach()
