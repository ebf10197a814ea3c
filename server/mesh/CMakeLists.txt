# Mesh blocks for remote viewers: meshing of map blocks (plain C++ on copied samples, no
# OpenVDB), Draco coding, the server's background mesher and a viewer's merged mesh.
find_package(draco REQUIRED GLOBAL)  # GLOBAL: client/viewer links the codec too

add_library(paintbrush_mesh STATIC
  block_mesh.cc
  draco_block.cc
  map_block_proto.cc
  merged_mesh.cc
  mesh_streamer.cc
  viewer_streams.cc)
target_link_libraries(paintbrush_mesh
  PUBLIC paintbrush::common paintbrush::transport
  PRIVATE draco::draco paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::mesh ALIAS paintbrush_mesh)
