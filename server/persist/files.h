// Durable files for the map folder: whole-or-absent writes (temporary name, fsync, rename, fsync
// of the folder) and reads that say which file failed.
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace paintbrush::persist {

// Writes `bytes` to path + ".tmp", fsyncs it, renames it to `path` and fsyncs the folder.
// UNAVAILABLE naming the file when any step fails (the temporary file is removed).
Status WriteFileDurably(const std::string& path, std::string_view bytes);
// The whole file; NOT_FOUND naming it when it cannot be read.
Result<std::string> ReadWholeFile(const std::string& path);
// fsync of a folder (after a rename or unlink in it); UNAVAILABLE naming it.
Status SyncFolder(const std::string& dir);

}  // namespace paintbrush::persist
