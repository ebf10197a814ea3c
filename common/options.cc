#include "common/options.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#ifndef PAINTBRUSH_SOURCE_DIR
#error "PAINTBRUSH_SOURCE_DIR must be defined by the build"
#endif

namespace paintbrush {
namespace {

class CollectingErrors : public google::protobuf::io::ErrorCollector {
 public:
  explicit CollectingErrors(std::string origin) : origin_(std::move(origin)) {}
  void AddError(int line, int column, const std::string& message) override {
    Add("error", line, column, message);
  }
  void AddWarning(int line, int column, const std::string& message) override {
    Add("warning", line, column, message);
  }
  const std::string& text() const { return text_; }

 private:
  void Add(const char* what, int line, int column, const std::string& message) {
    if (!text_.empty()) text_ += "\n";
    // Line and column are zero-based in protobuf's collector.
    text_ += origin_ + ":" + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " +
             what + ": " + message;
  }
  std::string origin_;
  std::string text_;
};

// The installed tree's shared files, relative to the running binary (<prefix>/bin/x ->
// <prefix>/share/paintbrush), when it holds deploy/; empty otherwise (a build-tree binary).
std::string InstalledRoot() {
  std::error_code error;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", error);
  if (error) return {};
  const std::filesystem::path root = exe.parent_path().parent_path() / "share" / "paintbrush";
  if (!std::filesystem::is_directory(root / "deploy", error)) return {};
  return root.string();
}

// $PAINTBRUSH_ROOT when set, else the source tree this binary was built from.
std::string SourceRoot() {
  if (const char* root = std::getenv("PAINTBRUSH_ROOT"); root != nullptr && *root != '\0') {
    return root;
  }
  return PAINTBRUSH_SOURCE_DIR;
}

}  // namespace

Status MergeOptionsText(const std::string& text, const std::string& origin,
                        google::protobuf::Message* message) {
  CollectingErrors errors(origin);
  google::protobuf::TextFormat::Parser parser;
  parser.RecordErrorsTo(&errors);
  parser.AllowUnknownField(false);
  parser.AllowUnknownExtension(false);
  if (!parser.MergeFromString(text, message)) {
    return {StatusCode::kInvalidArgument,
            errors.text().empty() ? origin + ": cannot parse as " + message->GetTypeName()
                                  : errors.text()};
  }
  return Status::Ok();
}

Status MergeOptionsFile(const std::string& path, google::protobuf::Message* message) {
  std::ifstream in(path);
  if (!in) return {StatusCode::kNotFound, "cannot read options file " + path};
  std::stringstream buffer;
  buffer << in.rdbuf();
  return MergeOptionsText(buffer.str(), path, message);
}

std::string OptionsToText(const google::protobuf::Message& message) {
  std::string out;
  google::protobuf::TextFormat::PrintToString(message, &out);
  return out;
}

std::string ProjectRoot() {
  if (const char* root = std::getenv("PAINTBRUSH_ROOT"); root != nullptr && *root != '\0') {
    return root;
  }
  // Computed once: the binary does not move while it runs.
  static const std::string installed = InstalledRoot();
  return installed.empty() ? SourceRoot() : installed;
}

std::string DataRoot() {
  if (const char* data = std::getenv("PAINTBRUSH_DATA"); data != nullptr && *data != '\0') {
    return data;
  }
  return SourceRoot() + "/../shared/data";
}

std::string DataPath(const std::string& relative) {
  if (!relative.empty() && relative.front() == '/') return relative;
  return DataRoot() + "/" + relative;
}

}  // namespace paintbrush
