# Every wire and options message of Paintbrush, compiled into one library.
# Included from the top-level CMakeLists.txt (not add_subdirectory) so that protobuf_generate
# places outputs at <build>/proto/x.pb.h, matching `import "proto/x.proto"` and
# `#include "proto/x.pb.h"`.
file(GLOB PAINTBRUSH_PROTOS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/proto/*.proto)
add_library(paintbrush_proto STATIC ${PAINTBRUSH_PROTOS})
protobuf_generate(TARGET paintbrush_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_BINARY_DIR})
target_include_directories(paintbrush_proto PUBLIC ${CMAKE_BINARY_DIR})
target_link_libraries(paintbrush_proto PUBLIC protobuf::libprotobuf)
add_library(paintbrush::proto ALIAS paintbrush_proto)
