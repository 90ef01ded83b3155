# app/: the echo4d command line (a thin layer over the libraries) and, later, the Qt6 workstation.
file(GLOB ECHO4D_CLI_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/commands/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/*.cpp)
list(FILTER ECHO4D_CLI_SOURCES EXCLUDE REGEX ".*/cli/main\\.cpp$")
# Everything but main() goes into a library so tests (and the workstation, later) call the same
# code: app/pipeline/ holds the study-level workflows (comparison of methods), app/commands/
# the thin argument-parsing layer over them.
add_library(echo4d_cli STATIC ${ECHO4D_CLI_SOURCES})
target_link_libraries(echo4d_cli PUBLIC echo4d_recon echo4d_acquisition Qt6::Core
  PRIVATE ${OpenCV_LIBS} VTK::CommonCore)
target_include_directories(echo4d_cli PRIVATE ${OpenCV_INCLUDE_DIRS})

add_executable(echo4d cli/main.cpp)
target_link_libraries(echo4d PRIVATE echo4d_cli)

# The Qt6 workstation window (app/workstation/), on the same libraries; a fuzz build
# (ECHO4D_FUZZ) needs the command line's library only.
if(NOT ECHO4D_FUZZ)
  add_subdirectory(workstation)
endif()
