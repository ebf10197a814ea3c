// Loading options from proto text files: code defaults first, then the file on top.
// A field the message does not have is an error that names the field and the file.
#pragma once

#include <string>

#include <google/protobuf/message.h>

#include "common/status.h"

namespace paintbrush {

// Parses proto text `text` into `message`, on top of what `message` already holds. `origin` names
// the text in errors ("deploy/server.pbtxt"). Unknown fields and syntax errors give
// INVALID_ARGUMENT with "origin:line:col: ..." messages.
Status MergeOptionsText(const std::string& text, const std::string& origin,
                        google::protobuf::Message* message);

// Reads `path` and merges it into `message` as above. NOT_FOUND when the file cannot be read.
Status MergeOptionsFile(const std::string& path, google::protobuf::Message* message);

// Proto text of a message, for logs and --print-options.
std::string OptionsToText(const google::protobuf::Message& message);

// Root of the shared recordings: $PAINTBRUSH_DATA, else ../shared/data relative to the project
// source tree ($PAINTBRUSH_ROOT, else the one this binary was built from). Every reader of real
// data goes through this one setting.
std::string DataRoot();
// `relative` under DataRoot() unless it is absolute.
std::string DataPath(const std::string& relative);
// The folder holding deploy/ (default options, DDS profiles): $PAINTBRUSH_ROOT; else, for an
// installed binary (<prefix>/bin), <prefix>/share/paintbrush when it holds deploy/; else the source
// tree the binary was built from (build-tree runs).
std::string ProjectRoot();

}  // namespace paintbrush
