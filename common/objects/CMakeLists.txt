# common/objects/: the structural object detectors (height, angle and depth segmentation of
# low-density point clouds), plain C++ on common's types, linked by the robot client and the
# server alike (paintbrush::objects).
add_library(paintbrush_objects STATIC
  angle_segmentation.cc
  depth_segmentation.cc
  detector_options.cc
  height_segmentation.cc
  level_cloud.cc
  object_detectors.cc
  scan_layers.cc)
target_link_libraries(paintbrush_objects
  PUBLIC paintbrush::common
  PRIVATE paintbrush_warnings paintbrush_optimise)
add_library(paintbrush::objects ALIAS paintbrush_objects)
