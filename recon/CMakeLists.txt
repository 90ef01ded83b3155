# recon/: the grids (rectilinear, cylindrical) and the geometry of rendering them: traversal,
# resampling, splatting, ray casting. Depends on render/ for the numerics.

# The grid types alone, shared by acquisition/ (which produces cylindrical volumes) and recon/
# (which renders them). Their one home is recon/grid/. A rectilinear volume hands out its cells
# as render::CellValues (render/segment.h), hence the link to echo4d_render.
# ZLIB (the NRRD reader's gzip encoding, recon/grid/nrrd_io) is used here alone, so found here.
find_package(ZLIB REQUIRED)
file(GLOB ECHO4D_GRID_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/grid/*.cpp)
add_library(echo4d_grid STATIC ${ECHO4D_GRID_SOURCES})
target_link_libraries(echo4d_grid PUBLIC echo4d_render Eigen3::Eigen PRIVATE ZLIB::ZLIB
  VTK::CommonCore VTK::CommonDataModel VTK::IOCore VTK::IOXML VTK::IOXMLParser VTK::IOImage)

# The renderers, one sub-folder per concern (docs/architecture.md gives the include order the
# test `module_order` enforces): mapping (echo -> σ, ε), hierarchy (k-d layouts), rectilinear
# (traversal, cp, pc, hierarchy, aeb/ftb), cylindrical (native casting), resample, splat.
set(ECHO4D_RECON_FOLDERS mapping hierarchy rectilinear cylindrical resample splat methods measure slice)
set(ECHO4D_RECON_SOURCES)
foreach(folder ${ECHO4D_RECON_FOLDERS})
  file(GLOB folder_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cpp)
  list(APPEND ECHO4D_RECON_SOURCES ${folder_sources})
endforeach()
add_library(echo4d_recon STATIC ${ECHO4D_RECON_SOURCES})
target_link_libraries(echo4d_recon PUBLIC echo4d_grid echo4d_render)
