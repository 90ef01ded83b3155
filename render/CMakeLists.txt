# render/: numerics of image formation (intervals, quadrature, controlled-precision and
# adaptive-bracketing integration, compositing, cameras, images). Depends on no other module.

# Infrastructure every module may use: errors and checks, atomic outputs, progress.
file(GLOB ECHO4D_UTIL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/util/*.cpp)
add_library(echo4d_util STATIC ${ECHO4D_UTIL_SOURCES})
target_link_libraries(echo4d_util PUBLIC echo4d_options)

file(GLOB ECHO4D_RENDER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(echo4d_render STATIC ${ECHO4D_RENDER_SOURCES})
target_link_libraries(echo4d_render
  PUBLIC echo4d_util Eigen3::Eigen
  PRIVATE OpenEXR::OpenEXR ${OpenCV_LIBS})
target_include_directories(echo4d_render PRIVATE ${OpenCV_INCLUDE_DIRS})
