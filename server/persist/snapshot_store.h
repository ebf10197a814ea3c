// Snapshots in the map folder: snapshot-NNNNNNNN/ holds one file per map block and the state
// file, and MANIFEST, written last, names every file with its size and CRC32C. The folder is
// written as snapshot-NNNNNNNN.tmp/ and renamed when whole, so a snapshot is whole or absent;
// one whose files disagree with its manifest is skipped (the previous one is kept for that).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "common/status.h"
#include "proto/persist.pb.h"

namespace paintbrush::persist {

std::string SnapshotPath(const std::string& dir, uint64_t index);

// Writes one snapshot. NOT thread safe (one snapshot at a time, on one thread).
class SnapshotWriter {
 public:
  // Starts snapshot `index` in `dir` (a stale .tmp folder of that index is removed).
  Status Begin(const std::string& dir, uint64_t index);
  // Writes one file durably and notes it in the manifest; `block` fields describe a map block.
  Status AddFile(const std::string& name, std::string_view bytes, proto::SnapshotFile info = {});
  // Writes the manifest (the fields other than files come from `manifest`), renames the folder
  // into place and syncs the map folder.
  Status Commit(proto::SnapshotManifest manifest);

 private:
  std::string dir_, tmp_;
  uint64_t index_ = 0;
  std::vector<proto::SnapshotFile> files_;
};

// A snapshot read back and checked: its manifest and every file's bytes (in manifest order).
struct LoadedSnapshot {
  proto::SnapshotManifest manifest;
  std::vector<std::string> contents;
};

// Snapshot indexes present in `dir` (whole folders, not .tmp), newest first.
std::vector<uint64_t> ListSnapshots(const std::string& dir);
// Reads snapshot `index` and checks every file against the manifest: UNPARSABLE_PAYLOAD naming
// the file that is missing, short or whose checksum does not match.
Result<LoadedSnapshot> LoadSnapshot(const std::string& dir, uint64_t index);
// Journal indexes present in `dir`, oldest first.
std::vector<uint64_t> ListJournals(const std::string& dir);
// Removes snapshots older than `keep_snapshot` and journals older than `keep_journal`.
void Prune(const std::string& dir, uint64_t keep_snapshot, uint64_t keep_journal);

}  // namespace paintbrush::persist
