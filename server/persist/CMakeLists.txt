# Durable state of the map folder (--map): CRC32C, the journal, snapshot folders and their
# manifests. Plain files and protobuf; the grids' own bytes come from server/map.
add_library(paintbrush_persist STATIC
  crc32c.cc
  files.cc
  journal.cc
  snapshot_store.cc)
target_link_libraries(paintbrush_persist
  PUBLIC paintbrush::common paintbrush::proto
  PRIVATE paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::persist ALIAS paintbrush_persist)
