# server/: the map (OpenVDB, confined to server/map/), fusion, raycasting, the service, paintbrush-server.
file(GLOB MAP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/map/*.cc)
add_library(paintbrush_map STATIC ${MAP_SOURCES})
target_link_libraries(paintbrush_map
  PUBLIC paintbrush::common paintbrush::semantics
  PRIVATE OpenVDB::openvdb TBB::tbb paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::map ALIAS paintbrush_map)
# The raycaster's per-pixel shading runs on vector lanes only where square roots need not set
# errno and arithmetic may be computed on both sides of a select (nothing here reads either).
set_source_files_properties(map/tsdf_raycast.cc PROPERTIES
  COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")

# Semantic learning in plain C++ (features, forest, CRF, labels): no OpenVDB, so cheap to compile.
file(GLOB SEMANTICS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/semantics/*.cc)
add_library(paintbrush_semantics STATIC ${SEMANTICS_SOURCES})
target_link_libraries(paintbrush_semantics
  PUBLIC paintbrush::common
  PRIVATE TBB::tbb paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::semantics ALIAS paintbrush_semantics)

file(GLOB SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER SERVER_SOURCES EXCLUDE REGEX ".*_main\\.cc$")
if(SERVER_SOURCES)
  add_library(paintbrush_server STATIC ${SERVER_SOURCES})
  target_link_libraries(paintbrush_server PUBLIC paintbrush::map paintbrush::semantics
    PRIVATE paintbrush_warnings paintbrush_optimise)
  add_library(paintbrush::server ALIAS paintbrush_server)
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server_main.cc)
  add_executable(paintbrush-server server_main.cc)
  target_link_libraries(paintbrush-server PRIVATE paintbrush::server paintbrush_warnings)
endif()
