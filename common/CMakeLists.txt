# common/: geometry, frames, codecs, options, timing and status (paintbrush::common), and the DDS
# transport with the map service interface (paintbrush::transport, in transport/).
add_library(paintbrush_common STATIC
  cli.cc
  frame_codec.cc
  geometry.cc
  member_role.cc
  options.cc
  parallel.cc
  rgbd_frame.cc
  stage_timer.cc
  status.cc)
target_compile_definitions(paintbrush_common PRIVATE PAINTBRUSH_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(paintbrush_common
  PUBLIC paintbrush::proto Eigen3::Eigen ${OpenCV_LIBS} Threads::Threads
  PRIVATE TBB::tbb paintbrush_warnings paintbrush_optimise)
target_include_directories(paintbrush_common PUBLIC ${OpenCV_INCLUDE_DIRS})
add_library(paintbrush::common ALIAS paintbrush_common)

idlc_generate(TARGET paintbrush_envelope_idl FILES ${CMAKE_CURRENT_SOURCE_DIR}/transport/envelope.idl
  WARNINGS no-implicit-extensibility)
# One static library around the idlc-generated C, so consumers link a single target.
add_library(paintbrush_envelope STATIC $<TARGET_PROPERTY:paintbrush_envelope_idl,INTERFACE_SOURCES>)
target_include_directories(paintbrush_envelope PUBLIC
  $<TARGET_PROPERTY:paintbrush_envelope_idl,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(paintbrush_envelope PUBLIC CycloneDDS::ddsc)

add_library(paintbrush_transport STATIC
  transport/dds_transport.cc
  transport/instance_gate.cc
  transport/remote_map_service.cc)
target_link_libraries(paintbrush_transport
  PUBLIC paintbrush::common paintbrush_envelope
  PRIVATE paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::transport ALIAS paintbrush_transport)
add_subdirectory(objects)
