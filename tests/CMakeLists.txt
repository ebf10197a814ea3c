# Tests: one gtest binary per source folder (tests/<folder> mirrors <folder>), the loopback
# integration tests, and the benchmark and evaluation programs.
if(PAINTBRUSH_BUILD_TESTS)
  find_package(GTest REQUIRED)
  include(GoogleTest)

  # Under a sanitizer every test (and the server and client processes it starts) stops at the
  # first report and fails. One variable each: gtest_discover_tests flattens list properties.
  # UBSan needs none: -fno-sanitize-recover=undefined makes its reports fatal.
  set(paintbrush_test_environment "")
  # Child-process waits (tests/integration/child_process.h) and ctest's timeout scale by how many
  # times slower than a plain build the tests run (PAINTBRUSH_TIME_SCALE, set in the top-level
  # CMakeLists.txt).
  math(EXPR paintbrush_test_timeout "600 * ${PAINTBRUSH_TIME_SCALE}")
  # The tests that are heavy arithmetic (fusing and raycasting hundreds of frames, rendering many
  # seeds) check the same outcomes on a smaller workload (tests/workload.h) where they run many
  # times slower: under a sanitizer by default.
  if(PAINTBRUSH_SANITIZE)
    set(paintbrush_small_default ON)
  else()
    set(paintbrush_small_default OFF)
  endif()
  option(PAINTBRUSH_SMALL_TEST_WORKLOADS "Heavy tests check their outcomes on smaller workloads"
    ${paintbrush_small_default})
  if(PAINTBRUSH_SANITIZE STREQUAL "address,undefined")
    set(paintbrush_test_environment
      ENVIRONMENT "ASAN_OPTIONS=halt_on_error=1:detect_leaks=1:check_initialization_order=1")
  elseif(PAINTBRUSH_SANITIZE STREQUAL "thread")
    set(paintbrush_test_environment ENVIRONMENT
      "TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1:suppressions=${CMAKE_CURRENT_SOURCE_DIR}/tsan.supp")
  endif()

  # paintbrush_test(NAME FOLDER SOURCES ... LIBS ...): the listed tests/<FOLDER>/*_test.cc as one
  # binary, each test registered with ctest.
  function(paintbrush_test name folder)
    cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
    list(TRANSFORM ARG_SOURCES PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/)
    add_executable(${name} ${ARG_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/test_isolation.cc)
    target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main paintbrush_warnings)
    target_compile_definitions(${name} PRIVATE
      PAINTBRUSH_BINARY_DIR="${CMAKE_BINARY_DIR}" PAINTBRUSH_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
      PAINTBRUSH_SMALL_TEST_WORKLOADS=$<BOOL:${PAINTBRUSH_SMALL_TEST_WORKLOADS}>)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
      PROPERTIES TIMEOUT ${paintbrush_test_timeout} ${paintbrush_test_environment})
  endfunction()

  paintbrush_test(common_tests common
    SOURCES
      cli_test.cc
      frame_codec_test.cc
      geometry_test.cc
      options_test.cc
      png_bomb_test.cc
    LIBS paintbrush::common)

  paintbrush_test(objects_tests common/objects
    SOURCES
      angle_segmentation_test.cc
      depth_segmentation_test.cc
      height_segmentation_test.cc
      object_detectors_test.cc
    LIBS paintbrush::objects paintbrush::sim paintbrush::datasets)

  paintbrush_test(transport_tests common/transport
    SOURCES
      dds_transport_test.cc
      instance_gate_test.cc
      writer_identity_test.cc
    LIBS paintbrush::transport)

  paintbrush_test(sim_tests client/sim
    SOURCES
      lidar_sim_test.cc
      office_world_test.cc
      procedural_texture_test.cc
      room_scene_test.cc
      room_trajectory_test.cc
      street_simulator_test.cc
      world_test.cc
    LIBS paintbrush::sim)

  paintbrush_test(datasets_tests client/datasets
    SOURCES
      lidar_dataset_test.cc
      middlebury_test.cc
      seven_scenes_test.cc
      sim_dataset_test.cc
      stereo_calibration_test.cc
      velodyne_pcap_test.cc
    LIBS paintbrush::datasets paintbrush::sim)

  paintbrush_test(sources_tests client/sources
    SOURCES
      room_source_test.cc
      scan_source_test.cc
      seven_scenes_source_test.cc
      sim_dataset_source_test.cc
      source_registry_test.cc
      street_source_test.cc
    LIBS paintbrush::sources)

  paintbrush_test(stereo_tests client/stereo
    SOURCES
      delaunay_test.cc
      disparity_depth_test.cc
      rectifier_test.cc
      support_stereo_test.cc
    LIBS paintbrush::stereo)

  paintbrush_test(vo_tests client/vo
    SOURCES
      visual_odometry_test.cc
    LIBS paintbrush::vo paintbrush::sim)

  paintbrush_test(laser_tests client/laser
    SOURCES
      laser_tracker_test.cc
    LIBS paintbrush::laser paintbrush::sim)

  paintbrush_test(client_tests client
    SOURCES
      client_options_test.cc
      commands_test.cc
      glasses_pipeline_test.cc
      robot_client_test.cc
      view_strip_test.cc
    LIBS paintbrush::client)

  paintbrush_test(voice_tests client/voice
    SOURCES
      command_grammar_test.cc
      glasses_cues_test.cc
      speech_recognizer_test.cc
      spoken_feedback_test.cc
    LIBS paintbrush::voice paintbrush::client)

  paintbrush_test(map_tests server/map
    SOURCES
      fusion_accuracy_test.cc
      label_grid_test.cc
      paging_test.cc
      raycast_bound_test.cc
      raycast_prediction_test.cc
      tsdf_map_test.cc
    LIBS paintbrush::map paintbrush::sim paintbrush::datasets)

  paintbrush_test(raycast_tests server/map/raycast
    SOURCES
      bounds_test.cc
      tile_filler_test.cc
    LIBS paintbrush::map)

  paintbrush_test(semantics_tests server/semantics
    SOURCES
      class_name_test.cc
      geometry_prior_test.cc
      label_store_test.cc
      mean_field_test.cc
      streaming_forest_test.cc
      vop_features_test.cc
    LIBS paintbrush::semantics)

  paintbrush_test(object_layer_tests server/objects
    SOURCES
      object_layer_test.cc
    LIBS paintbrush::object_layer)

  paintbrush_test(persist_tests server/persist
    SOURCES
      journal_test.cc
      map_snapshot_test.cc
      persist_server_test.cc
    LIBS paintbrush::server paintbrush::sim)

  paintbrush_test(server_tests server
    SOURCES
      admission_test.cc
      class_limit_test.cc
      frame_queue_test.cc
      map_colour_source_test.cc
      map_server_objects_test.cc
      map_server_sessions_test.cc
      member_views_test.cc
      relative_pose_test.cc
      map_server_test.cc
      semantic_mapper_test.cc
      sequence_gaps_test.cc
      sliced_label_test.cc
    LIBS paintbrush::server paintbrush::sim paintbrush::datasets)

  paintbrush_test(mesh_tests server/mesh
    SOURCES
      block_mesh_test.cc
      map_changes_test.cc
      mesh_streamer_test.cc
    LIBS paintbrush::mesh paintbrush::map)

  paintbrush_test(integration_tests integration
    SOURCES
      frame_flood_test.cc
      identity_test.cc
      loopback_test.cc
      partitions_test.cc
      persist_kill_test.cc
      robot_test.cc
      security_test.cc
      sessions_test.cc
      sharing_test.cc
      soak_test.cc
      vanished_server_test.cc
      viewer_limit_test.cc
      viewer_test.cc
    LIBS paintbrush::server paintbrush::client paintbrush::transport paintbrush::viewer)
  # The kill loop at full length (20 kills; the default run has 5): label long. It runs the same
  # test on the same domain, so it gets a DDS discovery tag and a temp folder of its own
  # (tests/test_isolation.cc keeps what the environment sets): ctest may run both at once.
  string(MD5 paintbrush_build_hash "${CMAKE_BINARY_DIR}")
  string(SUBSTRING "${paintbrush_build_hash}" 0 16 paintbrush_build_hash)
  set(paintbrush_long_tmp "${CMAKE_BINARY_DIR}/Testing/persist_kill_long")
  file(MAKE_DIRECTORY "${paintbrush_long_tmp}")
  add_test(NAME persist_kill.twenty_kills
    COMMAND integration_tests --gtest_filter=PersistKillTest.*)
  set_tests_properties(persist_kill.twenty_kills PROPERTIES LABELS long
    ENVIRONMENT
      "PAINTBRUSH_KILL_RESTARTS=20;PAINTBRUSH_DDS_TAG=pb-long-${paintbrush_build_hash};TEST_TMPDIR=${paintbrush_long_tmp}/"
    TIMEOUT ${paintbrush_test_timeout})

  # The soak (tests/integration/soak_test.cc): disabled in the discovery, run here for the issue's
  # 10 minutes (PAINTBRUSH_SOAK_S shortens it); about 11 minutes.
  add_test(NAME soak.ten_minutes
    COMMAND integration_tests --gtest_filter=SoakTest.* --gtest_also_run_disabled_tests)
  set_tests_properties(soak.ten_minutes PROPERTIES LABELS long TIMEOUT 1200)

  # The installed tree stands alone: installed to a temporary prefix and run from /tmp,
  # paintbrush-server reads the installed deploy/server.pbtxt (edited here to tell it apart from the
  # source tree's), and its --config default names that file.
  add_test(NAME install.server_reads_installed_options
    COMMAND sh -c [[
      set -eu
      prefix=$(mktemp -d)
      trap 'rm -rf "$prefix"' EXIT
      "$1" --install "$2" --prefix "$prefix" > /dev/null
      config="$prefix/share/paintbrush/deploy/server.pbtxt"
      sed -i 's/partition: "tile-0"/partition: "tile-installed"/' "$config"
      cd /tmp
      unset PAINTBRUSH_ROOT
      "$prefix/bin/paintbrush-server" --print-options > "$prefix/options.txt"
      grep -q 'partition: "tile-installed"' "$prefix/options.txt"
      "$prefix/bin/paintbrush-server" --help | grep -qF "(default: $config)"
    ]] sh ${CMAKE_COMMAND} ${CMAKE_BINARY_DIR})
  if(paintbrush_test_environment)
    set_tests_properties(install.server_reads_installed_options PROPERTIES
      ${paintbrush_test_environment})
  endif()
endif()

# Benchmarks and evaluations are programs that print one JSON line per suite. A sanitizer build
# (which runs the tests, not the timings) leaves them out: PAINTBRUSH_BUILD_BENCH=OFF.
if(NOT PAINTBRUSH_BUILD_BENCH)
  return()
endif()
add_executable(paintbrush-bench
  bench/bench_main.cc
  bench/client_bench.cc
  bench/fusion_bench.cc
  bench/glasses_walk.cc
  bench/objects_bench.cc
  bench/label_slices_bench.cc
  bench/fusion_slices_bench.cc
  bench/load_bench.cc
  bench/mesh_bench.cc
  bench/raycast_bench.cc
  bench/semantics_bench.cc
  bench/sim_bench.cc
  bench/street_bench.cc
  bench/street_paged_bench.cc
  bench/street_raycast_bench.cc
)
target_link_libraries(paintbrush-bench PRIVATE paintbrush::server paintbrush::client
  paintbrush::objects paintbrush::viewer paintbrush_warnings)
add_executable(paintbrush-eval
  eval/eval_main.cc
  bench/glasses_walk.cc
  eval/fusion_eval.cc
  eval/hostile_eval.cc
  eval/impersonation_eval.cc
  eval/laser_eval.cc
  eval/objects_eval.cc
  eval/reliability_eval.cc
  eval/room_eval.cc
  eval/semantics_eval.cc
  eval/sharing_eval.cc
  eval/stereo_eval.cc
  eval/street_eval.cc
  eval/vo_eval.cc
  eval/voice_calibration_eval.cc
  eval/voice_eval.cc
)
target_link_libraries(paintbrush-eval PRIVATE paintbrush::server paintbrush::client
  paintbrush::object_layer paintbrush::voice paintbrush_warnings)
# The hostile suite starts paintbrush-server, -client and -hostile from the build's bin/.
target_compile_definitions(paintbrush-eval PRIVATE PAINTBRUSH_BINARY_DIR="${CMAKE_BINARY_DIR}")
# A hostile client: one attack class against a server over DDS (the hostile eval runs it).
add_executable(paintbrush-hostile hostile/hostile_client.cc)
target_link_libraries(paintbrush-hostile PRIVATE paintbrush::transport paintbrush_warnings)
# The load test program; bench --suite load starts it from the build's bin/.
add_subdirectory(load)
target_compile_definitions(paintbrush-bench PRIVATE PAINTBRUSH_BINARY_DIR="${CMAKE_BINARY_DIR}")
add_dependencies(paintbrush-bench paintbrush-load)
add_dependencies(paintbrush-eval paintbrush-load paintbrush-viewer)  # the reliability soak
