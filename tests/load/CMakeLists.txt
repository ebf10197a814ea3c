# paintbrush-load: simulated mappers, pose-only users and viewers against one paintbrush-server on
# loopback (bench --suite load runs it). It replays the street walk of tests/bench/glasses_walk.
add_executable(paintbrush-load
  load_main.cc
  load_clients.cc
  load_report.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/../bench/glasses_walk.cc
)
target_link_libraries(paintbrush-load PRIVATE paintbrush::server paintbrush::client
  paintbrush_warnings)
# tests/integration/child_process.h (the server it starts) names the build's bin/.
target_compile_definitions(paintbrush-load PRIVATE PAINTBRUSH_BINARY_DIR="${CMAKE_BINARY_DIR}")
# It starts the server from its own folder.
add_dependencies(paintbrush-load paintbrush-server)
