// A small command-line parser for the Paintbrush binaries: --name value, --name=value, --flag.
// Unknown options are errors that name the option; --help prints the usage.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"

namespace paintbrush {

class CommandLine {
 public:
  explicit CommandLine(std::string program, std::string summary)
      : program_(std::move(program)), summary_(std::move(summary)) {}

  // Declares an option taking a value (with its default shown in --help) or a flag.
  void AddOption(const std::string& name, const std::string& help,
                 const std::string& default_value = "");
  void AddFlag(const std::string& name, const std::string& help);

  // Parses argv. INVALID_ARGUMENT naming the option for unknown options or missing values.
  Status Parse(int argc, char** argv);

  bool Has(const std::string& name) const { return values_.contains(name); }
  // The value given, or the declared default.
  std::string Get(const std::string& name) const;
  Result<double> GetDouble(const std::string& name) const;
  Result<int> GetInt(const std::string& name) const;
  // A numeric option overriding a field of the options file: when `name` was given, parses it
  // (GetDouble) and calls `set` with the value; OK when it was not given. With non_negative, a
  // negative value is INVALID_ARGUMENT ("--name must not be negative") and `set` is not called.
  Status OverrideNumber(const std::string& name, const std::function<void(double)>& set,
                        bool non_negative = false) const;
  std::string Usage() const;

 private:
  struct Spec {
    std::string help, default_value;
    bool takes_value;
  };
  const std::string program_, summary_;
  std::vector<std::string> order_;
  std::map<std::string, Spec> specs_;
  std::map<std::string, std::string> values_;
};

}  // namespace paintbrush
