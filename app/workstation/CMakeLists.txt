# app/workstation/: the Qt6 Widgets window (echo4d-workstation). core/ holds what the window is
# made of without being a widget (the study it shows, cameras, the timeline, the render service,
# the caches, the command line) so Qt Test can drive it headless; ui/ the widgets.
find_package(Qt6 REQUIRED COMPONENTS Widgets)
set(CMAKE_AUTOMOC ON)
file(GLOB ECHO4D_WORKSTATION_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/core/*.h
  ${CMAKE_CURRENT_SOURCE_DIR}/ui/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/ui/*.h)
add_library(echo4d_workstation STATIC ${ECHO4D_WORKSTATION_SOURCES})
target_link_libraries(echo4d_workstation PUBLIC echo4d_cli Qt6::Widgets)
target_compile_definitions(echo4d_workstation PRIVATE ECHO4D_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(echo4d-workstation main.cpp)
target_link_libraries(echo4d-workstation PRIVATE echo4d_workstation)
