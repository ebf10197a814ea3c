# server/: the map (OpenVDB, confined to map/), semantic learning (semantics/), the service with
# its DDS side, and paintbrush-server.

# Semantic learning in plain C++ (features, forest, CRF, labels): no OpenVDB, so cheap to compile.
# Its voxel keys, class ids and provenance are the label layer's plain types, from the header-only
# server/map/voxel_label.h (no link to the map).
add_library(paintbrush_semantics STATIC
  semantics/class_name.cc
  semantics/forest_serial.cc
  semantics/geometry_prior.cc
  semantics/label_store.cc
  semantics/mean_field.cc
  semantics/streaming_forest.cc
  semantics/vop_features.cc)
target_link_libraries(paintbrush_semantics
  PUBLIC paintbrush::common
  PRIVATE TBB::tbb paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::semantics ALIAS paintbrush_semantics)

# The map: TSDF, colour and the label layer beside them (OpenVDB), raycasting, surface voxels.
add_library(paintbrush_map STATIC
  map/block_extract.cc
  map/label_grid.cc
  map/label_view.cc
  map/paging.cc
  map/raycast/bounds.cc
  map/raycast/shading.cc
  map/raycast/task_graph.cc
  map/snapshot.cc
  map/surface_voxels.cc
  map/tsdf_map.cc)
target_link_libraries(paintbrush_map
  PUBLIC paintbrush::common
  PRIVATE OpenVDB::openvdb TBB::tbb paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::map ALIAS paintbrush_map)
# The raycaster's per-pixel loops (slab tests, march, interpolation, shading) run on vector lanes
# only where square roots need not set errno and arithmetic may be computed on both sides of a
# select (nothing here reads either).
set_source_files_properties(map/raycast/bounds.cc map/raycast/shading.cc map/raycast/task_graph.cc
  PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")

add_subdirectory(mesh)
add_subdirectory(persist)

add_library(paintbrush_server STATIC
  admission.cc
  dds_frontend.cc
  frame_queue.cc
  map_colour_source.cc
  map_server.cc
  map_server_alignment.cc
  map_server_export.cc
  map_server_mesh.cc
  map_server_objects.cc
  map_server_persist.cc
  map_server_semantics.cc
  map_server_sessions.cc
  relative_pose.cc
  semantic_mapper.cc
  sequence_gaps.cc
  view_render.cc)
target_link_libraries(paintbrush_server
  PUBLIC paintbrush::map paintbrush::mesh paintbrush::object_layer paintbrush::persist
    paintbrush::semantics
    paintbrush::transport
  PRIVATE TBB::tbb paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::server ALIAS paintbrush_server)

add_executable(paintbrush-server server_main.cc)
target_link_libraries(paintbrush-server PRIVATE paintbrush::server paintbrush_warnings)
add_subdirectory(objects)
