// The append-only journal between snapshots: one file per snapshot interval, named
// journal-NNNNNNNN.log, starting with an 8-byte magic; then records of
//   u32 body length | u32 CRC32C over the length's 4 bytes and the body | body
// (little-endian). A reader stops at the first record that is short (torn) or whose checksum
// does not match (corrupt); what follows is cut, never parsed.
#pragma once

#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>

#include "common/status.h"

namespace paintbrush::persist {

inline constexpr char kJournalMagic[8] = {'P', 'B', 'J', 'R', 'N', 'L', '0', '1'};
inline constexpr uint32_t kMaxJournalRecordBytes = 64u << 20;

// The file name of journal `index` in `dir`.
std::string JournalPath(const std::string& dir, uint64_t index);

// Appends records to one journal file at a time. Thread safe.
class JournalWriter {
 public:
  JournalWriter() = default;
  ~JournalWriter();
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;

  // Closes the current file (synced) and starts journal `index` in `dir` (created, its magic
  // written and synced, the folder synced). UNAVAILABLE naming the file. Prepare + Switch +
  // Retire.
  Status Start(const std::string& dir, uint64_t index);
  // The three steps of a switch, so that only the middle one need run while appends wait:
  // creates the next file (synced); makes it the one appended to; syncs and closes the old one.
  Status Prepare(const std::string& dir, uint64_t index);
  void Switch();
  Status Retire();
  // Appends one record (one write() call, so a kill -9 leaves it whole or torn at the tail).
  // With `sync`, fdatasyncs before returning. FAILED_PRECONDITION-like UNAVAILABLE when no
  // file is open or the write fails.
  Status Append(std::string_view body, bool sync);
  // fdatasync of what was appended (a no-op when nothing was since the last one).
  Status Sync();
  uint64_t index() const;
  uint64_t records() const;

 private:
  Status SyncLocked();
  mutable std::mutex mutex_;  // guards everything below
  int fd_ = -1;
  std::string path_;
  int next_fd_ = -1, old_fd_ = -1;  // prepared, and switched away from
  std::string next_path_, old_path_;
  uint64_t next_index_ = 0;
  uint64_t index_ = 0;
  uint64_t records_ = 0;
  bool unsynced_ = false;
};

// What reading a journal file found.
struct JournalScan {
  uint64_t records = 0;      // whole records handed to the callback
  uint64_t valid_bytes = 0;  // the file up to the end of the last whole record
  uint64_t file_bytes = 0;
  std::string problem;  // empty when the file ended cleanly; else why and at which offset
};

// Reads journal `path`, calling on_record with each whole record's body in order. A missing or
// foreign magic is NOT_FOUND / UNPARSABLE_PAYLOAD naming the file; a torn or corrupt record
// ends the scan (scan.problem names the file and offset).
Result<JournalScan> ScanJournal(const std::string& path,
                                const std::function<void(std::string_view body)>& on_record);
// Truncates the file to valid_bytes (cutting a torn or corrupt tail) and syncs it.
Status CutJournal(const std::string& path, uint64_t valid_bytes);

}  // namespace paintbrush::persist
