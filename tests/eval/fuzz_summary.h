// What the last scripts/fuzz.sh run reported (build-fuzz/fuzz_summary.json), for the suites
// that report the fuzzing beside their own figures (hostile, reliability).
#pragma once

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include "common/options.h"

namespace paintbrush::bench {

// {fuzz_inputs, fuzz_crashes} of the last run; NaN each (null in the JSON) without one.
inline std::pair<double, double> LastFuzzRun() {
  std::ifstream in(ProjectRoot() + "/build-fuzz/fuzz_summary.json");
  std::stringstream text;
  text << in.rdbuf();
  const auto field = [&](const std::string& key) {
    const std::string s = text.str();
    const size_t at = s.find("\"" + key + "\": ");
    return at == std::string::npos ? NAN : std::strtod(s.c_str() + at + key.size() + 4, nullptr);
  };
  return {field("fuzz_inputs"), field("fuzz_crashes")};
}

}  // namespace paintbrush::bench
