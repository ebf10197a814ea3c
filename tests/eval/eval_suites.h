// The suites of paintbrush-eval (accuracy against measurements or exact ground truth). Each lives
// in its own file; eval_main.cc lists them. The runner is shared with paintbrush-bench.
#pragma once

#include "tests/bench/suite.h"

namespace paintbrush::bench {

// Raycast depth of a fused 7-Scenes folder against each frame's measured depth.
Suite FusionEvalSuite();
// Raycast depth of the fused built-in room at held-out poses against the scene's exact depth.
Suite RoomEvalSuite();

}  // namespace paintbrush::bench
