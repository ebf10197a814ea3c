// paintbrush-bench: timing of the map's hot paths on real data. One suite per run; the last line
// of stdout is {"suite": NAME, "metrics": {...}} (see tests/bench/suite.h). Figures only: nothing
// here asserts a time.
#include "tests/bench/bench_suites.h"

int main(int argc, char** argv) {
  using namespace paintbrush::bench;
  return RunSuiteProgram(
      argc, argv, "paintbrush-bench",
      "Times the map's hot paths on real data and prints the figures; the last "
      "line of stdout is one JSON object {\"suite\", \"metrics\"}.",
      {FusionBenchSuite(), RaycastBenchSuite(), StreetRaycastBenchSuite(), StreetBenchSuite(),
       StreetPagedBenchSuite(), SimBenchSuite(), ClientBenchSuite(), SemanticsBenchSuite(),
       ObjectsBenchSuite(), LabelSlicesBenchSuite(), FusionSlicesBenchSuite(), MeshBenchSuite(),
       LoadBenchSuite()});
}
