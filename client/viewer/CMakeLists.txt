# paintbrush-viewer: a read-only member that merges the map's Draco mesh blocks (server/mesh's
# codec and merged mesh, plain C++ without OpenVDB) and writes or renders them.
add_library(paintbrush_viewer STATIC
  map_subscriber.cc
  mesh_output.cc
  web_server.cc
  ws_endpoint.cc)
target_link_libraries(paintbrush_viewer
  PUBLIC paintbrush_mesh paintbrush::transport
  PRIVATE Threads::Threads paintbrush_warnings paintbrush_optimise)
# websocketpp (header only) on standalone Asio, not Boost's; Debian's 0.8 is not valid C++20
# (template-ids as constructor names), so its one translation unit is C++17.
set_source_files_properties(ws_endpoint.cc PROPERTIES
  COMPILE_DEFINITIONS "ASIO_STANDALONE;_WEBSOCKETPP_CPP11_STL_" COMPILE_OPTIONS "-std=c++17")
add_library(paintbrush::viewer ALIAS paintbrush_viewer)

add_executable(paintbrush-viewer viewer_main.cc)
target_link_libraries(paintbrush-viewer PRIVATE paintbrush::viewer paintbrush_warnings)
