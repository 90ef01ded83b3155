# acquisition/: the analytic phantom and its simulated rotating-probe acquisition, and the
# sorting of digitized EKG-gated slices into one cylindrical volume per cardiac phase.
# Depends only on the grid types (recon/grid) and infrastructure (render/util).
# zlib: the CRC of each PNG chunk, checked before a frame is decoded (frame_source.cpp).
find_package(ZLIB REQUIRED)
file(GLOB ECHO4D_ACQUISITION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(echo4d_acquisition STATIC ${ECHO4D_ACQUISITION_SOURCES})
target_link_libraries(echo4d_acquisition
  PUBLIC echo4d_grid Qt6::Core
  PRIVATE ${OpenCV_LIBS} VTK::CommonCore VTK::CommonDataModel VTK::IOXML ZLIB::ZLIB)
target_include_directories(echo4d_acquisition PRIVATE ${OpenCV_INCLUDE_DIRS})
