# client/: the glasses' side. One library per folder, each depending only on the ones below it:
#   sim/       simulated worlds and sensors (street, office, room, stereo rig, VLP-16)
#   datasets/  readers and writers of recordings (7-Scenes, Middlebury, VLP-16 pcap, calibration,
#              the simulator's dataset folders)
#   stereo/, vo/, laser/  the glasses pipeline's stages
#   sources/   the one frame-source interface and its registry
# and, in this folder, the pipeline and paintbrush-client / paintbrush-sim.
function(paintbrush_client_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_library(paintbrush_${name} STATIC ${ARG_SOURCES})
  target_link_libraries(paintbrush_${name} PUBLIC ${ARG_DEPS}
    PRIVATE paintbrush_warnings paintbrush_optimise)
  add_library(paintbrush::${name} ALIAS paintbrush_${name})
endfunction()

paintbrush_client_module(sim
  SOURCES
    sim/laser_script.cc
    sim/lidar_sim.cc
    sim/office_world.cc
    sim/procedural_texture.cc
    sim/room_scene.cc
    sim/room_sequence.cc
    sim/room_trajectory.cc
    sim/sim_proto.cc
    sim/stereo_rig.cc
    sim/street_simulator.cc
    sim/street_walk.cc
    sim/street_world.cc
    sim/view_culling.cc
    sim/world.cc
  DEPS paintbrush::common)

paintbrush_client_module(datasets
  SOURCES
    datasets/lidar_dataset.cc
    datasets/middlebury.cc
    datasets/seven_scenes.cc
    datasets/sim_dataset.cc
    datasets/stereo_calibration.cc
    datasets/velodyne_pcap.cc
  DEPS paintbrush::sim paintbrush::common)

paintbrush_client_module(stereo
  SOURCES
    stereo/delaunay.cc
    stereo/disparity_depth.cc
    stereo/laser_prior.cc
    stereo/rectifier.cc
    stereo/support_stereo.cc
  DEPS paintbrush::datasets paintbrush::common)

paintbrush_client_module(vo
  SOURCES
    vo/photometric_refinement.cc
    vo/visual_odometry.cc
  DEPS paintbrush::common)

paintbrush_client_module(laser
  SOURCES
    laser/dot_tracker.cc
    laser/stereo_laser_tracker.cc
    laser/stroke_segmenter.cc
  DEPS paintbrush::common)

paintbrush_client_module(sources
  SOURCES
    sources/frame_source.cc
    sources/room_source.cc
    sources/scan_source.cc
    sources/seven_scenes_source.cc
    sources/sim_dataset_source.cc
    sources/source_registry.cc
    sources/street_source.cc
  DEPS paintbrush::sim paintbrush::datasets paintbrush::stereo paintbrush::common)

paintbrush_client_module(client
  SOURCES
    client_options.cc
    commands.cc
    glasses_pipeline.cc
    layer_plot.cc
    object_layer_subscriber.cc
    robot_client.cc
    view_strip.cc
  DEPS paintbrush::sources paintbrush::stereo paintbrush::vo paintbrush::laser paintbrush::objects
    paintbrush::transport)

add_subdirectory(voice)
add_subdirectory(viewer)

add_executable(paintbrush-client client_main.cc)
target_link_libraries(paintbrush-client PRIVATE paintbrush::client paintbrush::voice paintbrush::transport
  paintbrush_warnings)
add_executable(paintbrush-sim sim_main.cc)
target_link_libraries(paintbrush-sim PRIVATE paintbrush::datasets paintbrush::sim paintbrush_warnings)
