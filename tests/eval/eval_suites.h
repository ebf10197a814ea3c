// The suites of paintbrush-eval (accuracy against measurements or exact ground truth). Each lives
// in its own file; eval_main.cc lists them. The runner is shared with paintbrush-bench.
#pragma once

#include "tests/bench/suite.h"

namespace paintbrush::bench {

// Raycast depth of a fused 7-Scenes folder against each frame's measured depth.
Suite FusionEvalSuite();
// Raycast depth of the fused built-in room at held-out poses against the scene's exact depth.
Suite RoomEvalSuite();
// Visual odometry: drift on a simulated street walk and per-frame RPE on 7-Scenes.
Suite VoEvalSuite();
// Laser dot tracking, false detections and triangulation on simulated fast-pointer sequences.
Suite LaserEvalSuite();
// Support-point stereo (with and without the laser prior) against ground truth and StereoSGBM.
Suite StereoEvalSuite();
// People, chairs and doors from the simulated office's VLP-16 scans (common/objects/).
Suite ObjectsEvalSuite();
// Relative pose of a pose-only user in a shared session on the simulated street.
Suite SharingEvalSuite();
// The map of the glasses' street walk against the exact depth, at the true and the VO pose.
Suite StreetEvalSuite();
Suite SemanticsEvalSuite();  // Semantic Paintbrush protocol on the simulated street (strokes,
                             // train, test).
// Spoken commands on espeak-ng speech of the grammar, clean and with noise.
Suite VoiceEvalSuite();
// The open decoder's threshold chosen on speech that is not the voice suite's.
Suite VoiceCalibrationEvalSuite();
// Every attack class against a real server process while a normal client streams.
Suite HostileEvalSuite();
// The map folder: kills of a real server, restart after the street walk, damaged files.
Suite ReliabilityEvalSuite();

}  // namespace paintbrush::bench
