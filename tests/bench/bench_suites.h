// The suites of paintbrush-bench (timing). Each lives in its own file; bench_main.cc lists them.
#pragma once

#include "tests/bench/suite.h"

namespace paintbrush::bench {

// Fusion of a 7-Scenes folder into a fresh map per pass, every Fuse() timed.
Suite FusionBenchSuite();
// Raycasts at 640×480 from every frame's pose of a 7-Scenes folder fused once.
Suite RaycastBenchSuite();
Suite StreetRaycastBenchSuite();  // raycasts on a fused simulated street (big map)
// The helper's street walk through the glasses' depth and pose: fusion, raycast, growth, memory.
Suite StreetBenchSuite();
// The same walk there, back and there again under a 128 MiB resident cap: paging to disk and back.
Suite StreetPagedBenchSuite();
// Simulator speed: street stereo frame sets on one and all cores, VLP-16 scans per second.
Suite SimBenchSuite();
// Client pipeline stages per 640×480 frame: visual odometry and the laser tracker.
Suite ClientBenchSuite();
// Semantic learning on a synthetic street: forest predict/update, mean-field, VOP features.
Suite SemanticsBenchSuite();
// The structural object detectors together on 360° VLP-16 scans of the simulated office.
Suite ObjectsBenchSuite();
// How long one label at the edge's limits holds the map, whole and in slices.
Suite LabelSlicesBenchSuite();
Suite FusionSlicesBenchSuite();
// Mesh blocks on the street walk: meshing + Draco per block, ratio, viewer sync and latency.
Suite MeshBenchSuite();
// paintbrush-load on loopback: a mapper, viewers and 8, 16, 32 pose-only users against one server.
Suite LoadBenchSuite();

}  // namespace paintbrush::bench
