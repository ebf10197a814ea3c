// Suites of paintbrush-bench and paintbrush-eval: a registry entry per suite (name, one line of
// help, the options it reads, the function that measures) and the one main() both programs share.
// Every run prints one JSON object on the last line of stdout:
//   {"suite": "fusion", "metrics": {"fusion_ms_median": 12.5, ...}}
// Header only, because the two programs are built from separate folders (tests/bench, tests/eval).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "common/cli.h"
#include "common/options.h"
#include "common/status.h"

namespace paintbrush::bench {

// Named figures in the order the suite reports them.
using Metrics = std::vector<std::pair<std::string, double>>;

// The command-line settings a suite may read (Suite::options says which ones it does).
struct SuiteOptions {
  std::string dataset_dir;  // --dataset, resolved through DataPath()
  int threads = 0;          // --threads: map worker threads, 0 = all cores
  int repeat = 0;           // --repeat: passes over the data, 0 = the suite's default
  int seed = 0;             // --seed: the simulated scene's seed, 0 = the suite's default
  int frames = 0;           // --frames: the first frames of a walk only, 0 = all of them
  // --left, --right, --gt, --gt-scale: one stereo pair in the Middlebury layout (empty: none).
  std::string left, right, gt;
  double gt_scale = 1;
};

// One suite. Thread safety: `run` is called once, from main().
struct Suite {
  std::string name;
  std::string help;                  // one line for --help
  std::vector<std::string> options;  // of "dataset", "threads", "repeat", "seed", "frames", "left",
                                     // "right", "gt", "gt-scale": what `run` reads
  // The figures, or why there are none: NOT_FOUND for missing data (exit code 1), INVALID_ARGUMENT
  // for bad settings (exit code 2), anything else for data that cannot be used (exit code 1).
  std::function<Result<Metrics>(const SuiteOptions&)> run;
};

// Progress for humans, on stderr so that stdout stays machine-readable.
template <typename... Args>
void Progress(const char* format, Args... args) {
  std::fprintf(stderr, format, args...);
  std::fflush(stderr);
}

// A number as JSON: integers without a fraction, others with 6 significant digits; null for
// NaN and infinities (which JSON cannot hold).
inline std::string JsonNumber(double value) {
  if (!std::isfinite(value)) return "null";
  char text[64];
  if (value == std::floor(value) && std::abs(value) < 1e15) {
    std::snprintf(text, sizeof(text), "%.0f", value);
  } else {
    std::snprintf(text, sizeof(text), "%.6g", value);
  }
  return text;
}

inline std::string JsonString(const std::string& value) {
  std::string out = "\"";
  for (const char c : value) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char escaped[8];
      std::snprintf(escaped, sizeof(escaped), "\\u%04x", c);
      out += escaped;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// {"suite": NAME, "metrics": {name: number, ...}} on one line.
inline std::string SuiteResultJson(const std::string& suite, const Metrics& metrics) {
  std::string out = "{\"suite\": " + JsonString(suite) + ", \"metrics\": {";
  for (size_t i = 0; i < metrics.size(); ++i) {
    if (i > 0) out += ", ";
    out += JsonString(metrics[i].first) + ": " + JsonNumber(metrics[i].second);
  }
  return out + "}}";
}

namespace internal {

inline bool Contains(const std::vector<std::string>& names, const std::string& name) {
  return std::ranges::find(names, name) != names.end();
}

// One line per suite: name and help; without the last newline when `trim`.
inline std::string SuiteList(const std::vector<Suite>& suites, bool trim = false) {
  std::string out;
  for (const Suite& suite : suites) {
    std::string left = "  " + suite.name;
    if (left.size() < 28) left.resize(28, ' ');
    out += left + " " + suite.help + "\n";
  }
  if (trim && !out.empty()) out.pop_back();
  return out;
}

}  // namespace internal

namespace internal {

// Which of the optional settings any suite of a program reads.
struct OptionalSettings {
  bool dataset = false, repeat = false, seed = false, pair = false, frames = false;
};

inline OptionalSettings SettingsOf(const std::vector<Suite>& suites) {
  OptionalSettings any;
  for (const Suite& suite : suites) {
    any.dataset |= Contains(suite.options, "dataset");
    any.repeat |= Contains(suite.options, "repeat");
    any.seed |= Contains(suite.options, "seed");
    any.pair |= Contains(suite.options, "left");
    any.frames |= Contains(suite.options, "frames");
  }
  return any;
}

// The program's options. Options only some programs have (--repeat in paintbrush-bench) are
// declared only there, so that elsewhere they are unknown options.
inline void DeclareOptions(const OptionalSettings& any, CommandLine* cli) {
  cli->AddOption("suite", "which suite to run (see Suites below)");
  if (any.dataset) {
    cli->AddOption("dataset",
                   "folder in the 7-Scenes layout; a relative path is under the data root " +
                       DataRoot() + " ($PAINTBRUSH_DATA)",
                   "rgbd/7scenes-chess-50");
  }
  cli->AddOption("threads", "map worker threads, 0 = all cores", "0");
  if (any.repeat) cli->AddOption("repeat", "passes over the data, 0 = the suite's default", "0");
  if (any.seed) cli->AddOption("seed", "the simulated scene's seed, 0 = the suite's default", "0");
  if (any.frames) cli->AddOption("frames", "the first frames of the walk only, 0 = all", "0");
  if (any.pair) {
    cli->AddOption("left", "left image of a stereo pair (Middlebury layout)");
    cli->AddOption("right", "right image of the pair");
    cli->AddOption("gt", "ground-truth disparity of the left image (0 = unknown)");
    cli->AddOption("gt-scale", "disparity = ground-truth value / gt-scale", "1");
  }
  cli->AddFlag("json", "print only the JSON line on stdout (progress stays on stderr)");
  cli->AddFlag("help", "show this help");
}

// The suite --suite names, or INVALID_ARGUMENT (none named, an unknown one, or an option given
// that it does not read).
inline Result<const Suite*> ChosenSuite(const CommandLine& cli, const std::vector<Suite>& suites) {
  if (!cli.Has("suite")) {
    return Status(StatusCode::kInvalidArgument,
                  "--suite is required; one of:\n" + SuiteList(suites, true));
  }
  const Suite* suite = nullptr;
  for (const Suite& s : suites) {
    if (s.name == cli.Get("suite")) suite = &s;
  }
  if (suite == nullptr) {
    return Status(StatusCode::kInvalidArgument,
                  "unknown suite '" + cli.Get("suite") + "'; one of:\n" + SuiteList(suites, true));
  }
  for (const char* name :
       {"dataset", "threads", "repeat", "seed", "frames", "left", "right", "gt", "gt-scale"}) {
    if (cli.Has(name) && !Contains(suite->options, name)) {
      return Status(StatusCode::kInvalidArgument,
                    "suite " + suite->name + " does not use --" + name);
    }
  }
  return suite;
}

// The settings on the command line, or INVALID_ARGUMENT for a bad value.
inline Result<SuiteOptions> ReadSuiteOptions(const CommandLine& cli, const OptionalSettings& any) {
  SuiteOptions options;
  if (any.dataset) options.dataset_dir = DataPath(cli.Get("dataset"));
  const auto count = [&](const std::string& name, int* out) -> Status {
    Result<int> value = cli.GetInt(name);
    if (!value.ok()) return value.status();
    if (*value < 0) return {StatusCode::kInvalidArgument, "--" + name + " must be ≥ 0"};
    *out = *value;
    return Status::Ok();
  };
  if (Status s = count("threads", &options.threads); !s.ok()) return s;
  if (any.repeat) {
    if (Status s = count("repeat", &options.repeat); !s.ok()) return s;
  }
  if (any.seed) {
    if (Status s = count("seed", &options.seed); !s.ok()) return s;
  }
  if (any.frames) {
    if (Status s = count("frames", &options.frames); !s.ok()) return s;
  }
  if (any.pair) {
    options.left = cli.Get("left");
    options.right = cli.Get("right");
    options.gt = cli.Get("gt");
    Result<double> scale = cli.GetDouble("gt-scale");
    if (!scale.ok()) return scale.status();
    options.gt_scale = *scale;
  }
  return options;
}

}  // namespace internal

// main() of a suite program: parses the options, runs the suite named by --suite and prints its
// metrics (a table unless --json) and then the JSON line. Exit codes: 0 measured, 1 the suite
// failed (missing or unusable data), 2 usage error (unknown suite or option, bad value).
inline int RunSuiteProgram(int argc, char** argv, const std::string& program,
                           const std::string& summary, const std::vector<Suite>& suites) {
  const internal::OptionalSettings any = internal::SettingsOf(suites);
  CommandLine cli(program, summary);
  internal::DeclareOptions(any, &cli);
  const auto usage_error = [&](const std::string& message) {
    std::fprintf(stderr, "%s: %s\n", program.c_str(), message.c_str());
    return 2;
  };
  if (Status s = cli.Parse(argc, argv); !s.ok()) return usage_error(s.message());
  if (cli.Has("help")) {
    std::printf("%s\nSuites:\n%s", cli.Usage().c_str(), internal::SuiteList(suites).c_str());
    return 0;
  }
  const Result<const Suite*> suite = internal::ChosenSuite(cli, suites);
  if (!suite.ok()) return usage_error(suite.status().message());
  const Result<SuiteOptions> options = internal::ReadSuiteOptions(cli, any);
  if (!options.ok()) return usage_error(options.status().message());

  Result<Metrics> metrics = (*suite)->run(*options);
  if (!metrics.ok()) {
    std::fprintf(stderr, "%s: suite %s: %s\n", program.c_str(), (*suite)->name.c_str(),
                 metrics.status().ToString().c_str());
    return metrics.status().code() == StatusCode::kInvalidArgument ? 2 : 1;
  }
  if (!cli.Has("json")) {
    std::printf("%s --suite %s\n", program.c_str(), (*suite)->name.c_str());
    for (const auto& [name, value] : *metrics) {
      std::printf("  %-32s %s\n", name.c_str(), JsonNumber(value).c_str());
    }
  }
  std::printf("%s\n", SuiteResultJson((*suite)->name, *metrics).c_str());
  return 0;
}

}  // namespace paintbrush::bench
