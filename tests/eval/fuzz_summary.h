// What the last scripts/fuzz.sh run reported (build-fuzz/fuzz_summary.json), for the suites
// that report the fuzzing beside their own figures (hostile, reliability), and the JSON field
// reader they share.
#pragma once

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include "common/options.h"

namespace paintbrush::bench {

// The number after "key": in a JSON line (NaN when absent).
inline double JsonField(const std::string& text, const std::string& key) {
  const size_t at = text.find("\"" + key + "\": ");
  if (at == std::string::npos) return NAN;
  return std::strtod(text.c_str() + at + key.size() + 4, nullptr);
}

// {fuzz_inputs, fuzz_crashes} of the last run; NaN each (null in the JSON) without one.
inline std::pair<double, double> LastFuzzRun() {
  std::ifstream in(ProjectRoot() + "/build-fuzz/fuzz_summary.json");
  std::stringstream text;
  text << in.rdbuf();
  return {JsonField(text.str(), "fuzz_inputs"), JsonField(text.str(), "fuzz_crashes")};
}

}  // namespace paintbrush::bench
