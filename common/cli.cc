#include "common/cli.h"

#include <cstdlib>

namespace paintbrush {

void CommandLine::AddOption(const std::string& name, const std::string& help,
                            const std::string& default_value) {
  order_.push_back(name);
  specs_[name] = {help, default_value, true};
}

void CommandLine::AddFlag(const std::string& name, const std::string& help) {
  order_.push_back(name);
  specs_[name] = {help, "", false};
}

Status CommandLine::Parse(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg.rfind("--", 0) != 0) {
      return {StatusCode::kInvalidArgument, "unexpected argument '" + arg + "' (see --help)"};
    }
    arg = arg.substr(2);
    std::string value;
    bool has_value = false;
    if (const size_t eq = arg.find('='); eq != std::string::npos) {
      value = arg.substr(eq + 1);
      arg = arg.substr(0, eq);
      has_value = true;
    }
    const auto spec = specs_.find(arg);
    if (spec == specs_.end()) {
      return {StatusCode::kInvalidArgument, "unknown option --" + arg + " (see --help)"};
    }
    if (spec->second.takes_value && !has_value) {
      if (i + 1 >= argc)
        return {StatusCode::kInvalidArgument, "option --" + arg + " needs a value"};
      value = argv[++i];
    } else if (!spec->second.takes_value && has_value) {
      return {StatusCode::kInvalidArgument, "option --" + arg + " takes no value"};
    }
    values_[arg] = value;
  }
  return Status::Ok();
}

std::string CommandLine::Get(const std::string& name) const {
  if (const auto it = values_.find(name); it != values_.end()) return it->second;
  const auto spec = specs_.find(name);
  return spec == specs_.end() ? "" : spec->second.default_value;
}

Result<double> CommandLine::GetDouble(const std::string& name) const {
  const std::string text = Get(name);
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (text.empty() || end == nullptr || *end != '\0') {
    return Status(StatusCode::kInvalidArgument,
                  "--" + name + " needs a number, got '" + text + "'");
  }
  return value;
}

Status CommandLine::OverrideNumber(const std::string& name, const std::function<void(double)>& set,
                                   bool non_negative) const {
  if (!Has(name)) return Status::Ok();
  Result<double> value = GetDouble(name);
  if (!value.ok()) return value.status();
  if (non_negative && *value < 0) {
    return Status(StatusCode::kInvalidArgument, "--" + name + " must not be negative");
  }
  set(*value);
  return Status::Ok();
}

Result<int> CommandLine::GetInt(const std::string& name) const {
  const std::string text = Get(name);
  char* end = nullptr;
  const long value = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end == nullptr || *end != '\0') {
    return Status(StatusCode::kInvalidArgument,
                  "--" + name + " needs a whole number, got '" + text + "'");
  }
  return static_cast<int>(value);
}

std::string CommandLine::Usage() const {
  std::string out = "Usage: " + program_ + " [options]\n" + summary_ + "\n\nOptions:\n";
  for (const std::string& name : order_) {
    const Spec& spec = specs_.at(name);
    std::string left = "  --" + name + (spec.takes_value ? " VALUE" : "");
    if (left.size() < 28) left.resize(28, ' ');
    out += left + " " + spec.help;
    if (!spec.default_value.empty()) out += " (default: " + spec.default_value + ")";
    out += "\n";
  }
  return out;
}

}  // namespace paintbrush
