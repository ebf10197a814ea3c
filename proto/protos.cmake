# Every wire and options message of Paintbrush, compiled into one library.
# Included from the top-level CMakeLists.txt (not add_subdirectory) so that protobuf_generate
# places outputs at <build>/proto/x.pb.h, matching `import "proto/x.proto"` and
# `#include "proto/x.pb.h"`.
add_library(paintbrush_proto STATIC
  ${CMAKE_SOURCE_DIR}/proto/client_options.proto
  ${CMAKE_SOURCE_DIR}/proto/command.proto
  ${CMAKE_SOURCE_DIR}/proto/frame.proto
  ${CMAKE_SOURCE_DIR}/proto/geometry.proto
  ${CMAKE_SOURCE_DIR}/proto/load_options.proto
  ${CMAKE_SOURCE_DIR}/proto/map_block.proto
  ${CMAKE_SOURCE_DIR}/proto/map_options.proto
  ${CMAKE_SOURCE_DIR}/proto/mesh_options.proto
  ${CMAKE_SOURCE_DIR}/proto/object_layer_state.proto
  ${CMAKE_SOURCE_DIR}/proto/objects.proto
  ${CMAKE_SOURCE_DIR}/proto/objects_options.proto
  ${CMAKE_SOURCE_DIR}/proto/persist.proto
  ${CMAKE_SOURCE_DIR}/proto/semantic_mode.proto
  ${CMAKE_SOURCE_DIR}/proto/semantics.proto
  ${CMAKE_SOURCE_DIR}/proto/session.proto
  ${CMAKE_SOURCE_DIR}/proto/server_options.proto
  ${CMAKE_SOURCE_DIR}/proto/sim_dataset.proto
  ${CMAKE_SOURCE_DIR}/proto/sim_options.proto
  ${CMAKE_SOURCE_DIR}/proto/status.proto
  ${CMAKE_SOURCE_DIR}/proto/transport_options.proto
  ${CMAKE_SOURCE_DIR}/proto/view.proto
  ${CMAKE_SOURCE_DIR}/proto/viewer_options.proto
  ${CMAKE_SOURCE_DIR}/proto/voice_options.proto)
protobuf_generate(TARGET paintbrush_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_BINARY_DIR})
target_include_directories(paintbrush_proto PUBLIC ${CMAKE_BINARY_DIR})
target_link_libraries(paintbrush_proto PUBLIC protobuf::libprotobuf)
add_library(paintbrush::proto ALIAS paintbrush_proto)
