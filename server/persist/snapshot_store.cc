#include "server/persist/snapshot_store.h"

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <functional>

#include "server/persist/crc32c.h"
#include "server/persist/files.h"
#include "server/persist/journal.h"

namespace paintbrush::persist {
namespace {

namespace fs = std::filesystem;
constexpr char kManifest[] = "MANIFEST";

// Indexes of the entries of `dir` named prefix + 8 digits + suffix exactly.
std::vector<uint64_t> Indexes(const std::string& dir, const std::string& prefix,
                              const std::string& suffix) {
  std::vector<uint64_t> out;
  std::error_code error;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir, error)) {
    const std::string name = entry.path().filename().string();
    if (name.size() != prefix.size() + 8 + suffix.size() || name.rfind(prefix, 0) != 0 ||
        name.substr(prefix.size() + 8) != suffix) {
      continue;
    }
    const std::string digits = name.substr(prefix.size(), 8);
    if (!std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; }))
      continue;
    out.push_back(std::stoull(digits));
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

std::string SnapshotPath(const std::string& dir, uint64_t index) {
  char name[64];
  std::snprintf(name, sizeof(name), "snapshot-%08" PRIu64, index);
  return (fs::path(dir) / name).string();
}

Status SnapshotWriter::Begin(const std::string& dir, uint64_t index) {
  dir_ = dir;
  index_ = index;
  tmp_ = SnapshotPath(dir, index) + ".tmp";
  files_.clear();
  std::error_code error;
  fs::remove_all(tmp_, error);
  if (!fs::create_directories(tmp_, error) || error) {
    return {StatusCode::kUnavailable, "cannot create " + tmp_ + ": " + error.message()};
  }
  return Status::Ok();
}

Status SnapshotWriter::AddFile(const std::string& name, std::string_view bytes,
                               proto::SnapshotFile info) {
  if (Status s = WriteFileDurably((fs::path(tmp_) / name).string(), bytes); !s.ok()) return s;
  info.set_name(name);
  info.set_bytes(bytes.size());
  info.set_crc32c(Crc32c(bytes));
  files_.push_back(std::move(info));
  return Status::Ok();
}

Status SnapshotWriter::Commit(proto::SnapshotManifest manifest) {
  manifest.set_snapshot_index(index_);
  manifest.clear_files();
  for (const proto::SnapshotFile& f : files_) *manifest.add_files() = f;
  manifest.set_written_unix_ms(std::chrono::duration_cast<std::chrono::milliseconds>(
                                   std::chrono::system_clock::now().time_since_epoch())
                                   .count());
  const std::string bytes = manifest.SerializeAsString();
  if (Status s = WriteFileDurably((fs::path(tmp_) / kManifest).string(), bytes); !s.ok()) return s;
  const std::string final_path = SnapshotPath(dir_, index_);
  std::error_code error;
  fs::remove_all(final_path, error);
  fs::rename(tmp_, final_path, error);
  if (error) {
    return {StatusCode::kUnavailable, "cannot rename " + tmp_ + ": " + error.message()};
  }
  return SyncFolder(dir_);
}

std::vector<uint64_t> ListSnapshots(const std::string& dir) {
  std::vector<uint64_t> out = Indexes(dir, "snapshot-", "");
  std::sort(out.begin(), out.end(), std::greater<>());
  return out;
}

std::vector<uint64_t> ListJournals(const std::string& dir) {
  return Indexes(dir, "journal-", ".log");
}

Result<LoadedSnapshot> LoadSnapshot(const std::string& dir, uint64_t index) {
  const std::string path = SnapshotPath(dir, index);
  const auto corrupt = [&](const std::string& why) {
    return Status(StatusCode::kUnparsablePayload, "snapshot " + path + ": " + why);
  };
  Result<std::string> manifest_bytes = ReadWholeFile((fs::path(path) / kManifest).string());
  if (!manifest_bytes.ok()) return corrupt("its manifest is missing");
  LoadedSnapshot loaded;
  if (!loaded.manifest.ParseFromString(*manifest_bytes)) return corrupt("its manifest is corrupt");
  for (const proto::SnapshotFile& f : loaded.manifest.files()) {
    Result<std::string> bytes = ReadWholeFile((fs::path(path) / f.name()).string());
    if (!bytes.ok()) return corrupt("file " + f.name() + " is missing");
    if (bytes->size() != f.bytes() || Crc32c(*bytes) != f.crc32c()) {
      return corrupt("file " + f.name() + " does not match its checksum");
    }
    loaded.contents.push_back(std::move(bytes).value());
  }
  return loaded;
}

void Prune(const std::string& dir, uint64_t keep_snapshot, uint64_t keep_journal) {
  std::error_code error;
  for (uint64_t index : ListSnapshots(dir)) {
    if (index < keep_snapshot) fs::remove_all(SnapshotPath(dir, index), error);
  }
  for (uint64_t index : ListJournals(dir)) {
    if (index < keep_journal) fs::remove(JournalPath(dir, index), error);
  }
  SyncFolder(dir);
}

}  // namespace paintbrush::persist
