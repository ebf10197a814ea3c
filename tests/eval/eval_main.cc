// paintbrush-eval: accuracy of the map against real measurements and exact ground truth. One
// suite per run; the last line of stdout is {"suite": NAME, "metrics": {...}} (see
// tests/bench/suite.h).
#include "tests/eval/eval_suites.h"
#include "tests/eval/impersonation_eval.h"

int main(int argc, char** argv) {
  using namespace paintbrush::bench;
  return RunSuiteProgram(
      argc, argv, "paintbrush-eval",
      "Measures the map's accuracy against measured or exact depth and prints "
      "the figures; the last line of stdout is one JSON object "
      "{\"suite\", \"metrics\"}.",
      {FusionEvalSuite(), RoomEvalSuite(), VoEvalSuite(), LaserEvalSuite(), StereoEvalSuite(),
       SemanticsEvalSuite(), ObjectsEvalSuite(), VoiceEvalSuite(), VoiceCalibrationEvalSuite(),
       SharingEvalSuite(), StreetEvalSuite(), HostileEvalSuite(), ImpersonationEvalSuite(),
       ReliabilityEvalSuite()});
}
