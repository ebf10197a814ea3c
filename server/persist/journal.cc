#include "server/persist/journal.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "server/persist/crc32c.h"
#include "server/persist/files.h"

namespace paintbrush::persist {
namespace {

void PutU32(uint32_t v, char* out) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((v >> (8 * i)) & 0xff);
}
uint32_t GetU32(const char* in) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i)
    v |= static_cast<uint32_t>(static_cast<unsigned char>(in[i])) << (8 * i);
  return v;
}

// The checksum of a record: over its length field, then its body.
uint32_t RecordCrc(const char* length_bytes, std::string_view body) {
  return Crc32c(body, Crc32c(length_bytes, 4));
}

Status WriteAll(int fd, const std::string& bytes, const std::string& path) {
  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      return {StatusCode::kUnavailable, "cannot append to " + path + ": " + std::strerror(errno)};
    }
    written += static_cast<size_t>(n);
  }
  return Status::Ok();
}

}  // namespace

std::string JournalPath(const std::string& dir, uint64_t index) {
  char name[64];
  std::snprintf(name, sizeof(name), "journal-%08" PRIu64 ".log", index);
  return (std::filesystem::path(dir) / name).string();
}

JournalWriter::~JournalWriter() {
  std::lock_guard lock(mutex_);
  for (int fd : {fd_, next_fd_, old_fd_}) {
    if (fd < 0) continue;
    ::fdatasync(fd);
    ::close(fd);
  }
}

Status JournalWriter::Start(const std::string& dir, uint64_t index) {
  if (Status s = Prepare(dir, index); !s.ok()) return s;
  Switch();
  return Retire();
}

Status JournalWriter::Prepare(const std::string& dir, uint64_t index) {
  const std::string path = JournalPath(dir, index);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) {
    return {StatusCode::kUnavailable, "cannot create " + path + ": " + std::strerror(errno)};
  }
  Status s = WriteAll(fd, std::string(kJournalMagic, sizeof(kJournalMagic)), path);
  if (s.ok() && ::fdatasync(fd) != 0) {
    s = Status(StatusCode::kUnavailable, "cannot sync " + path + ": " + std::strerror(errno));
  }
  if (s.ok()) s = SyncFolder(dir);
  if (!s.ok()) {
    ::close(fd);
    return s;
  }
  std::lock_guard lock(mutex_);
  if (next_fd_ >= 0) ::close(next_fd_);
  next_fd_ = fd;
  next_path_ = path;
  next_index_ = index;
  return Status::Ok();
}

void JournalWriter::Switch() {
  std::lock_guard lock(mutex_);
  if (next_fd_ < 0) return;
  if (old_fd_ >= 0) ::close(old_fd_);
  old_fd_ = fd_;
  old_path_ = path_;
  fd_ = next_fd_;
  path_ = next_path_;
  index_ = next_index_;
  next_fd_ = -1;
  unsynced_ = false;
}

Status JournalWriter::Retire() {
  int fd = -1;
  std::string path;
  {
    std::lock_guard lock(mutex_);
    std::swap(fd, old_fd_);
    path = old_path_;
  }
  if (fd < 0) return Status::Ok();
  const bool synced = ::fdatasync(fd) == 0;
  ::close(fd);
  if (!synced) {
    return {StatusCode::kUnavailable, "cannot sync " + path + ": " + std::strerror(errno)};
  }
  return Status::Ok();
}

Status JournalWriter::Append(std::string_view body, bool sync) {
  if (body.size() > kMaxJournalRecordBytes) {
    return {StatusCode::kInvalidArgument,
            "a journal record of " + std::to_string(body.size()) + " bytes is over the limit"};
  }
  std::string record(8 + body.size(), '\0');
  PutU32(static_cast<uint32_t>(body.size()), record.data());
  PutU32(RecordCrc(record.data(), body), record.data() + 4);
  std::memcpy(record.data() + 8, body.data(), body.size());
  std::lock_guard lock(mutex_);
  if (fd_ < 0) return {StatusCode::kUnavailable, "the journal is not open"};
  if (Status s = WriteAll(fd_, record, path_); !s.ok()) return s;
  ++records_;
  unsynced_ = true;
  return sync ? SyncLocked() : Status::Ok();
}

Status JournalWriter::Sync() {
  std::lock_guard lock(mutex_);
  return SyncLocked();
}

Status JournalWriter::SyncLocked() {
  if (fd_ < 0 || !unsynced_) return Status::Ok();
  if (::fdatasync(fd_) != 0) {
    return {StatusCode::kUnavailable, "cannot sync " + path_ + ": " + std::strerror(errno)};
  }
  unsynced_ = false;
  return Status::Ok();
}

uint64_t JournalWriter::index() const {
  std::lock_guard lock(mutex_);
  return index_;
}

uint64_t JournalWriter::records() const {
  std::lock_guard lock(mutex_);
  return records_;
}

Result<JournalScan> ScanJournal(const std::string& path,
                                const std::function<void(std::string_view body)>& on_record) {
  Result<std::string> bytes = ReadWholeFile(path);
  if (!bytes.ok()) return bytes.status();
  const std::string& data = *bytes;
  JournalScan scan;
  scan.file_bytes = data.size();
  if (data.size() < sizeof(kJournalMagic) ||
      std::memcmp(data.data(), kJournalMagic, sizeof(kJournalMagic)) != 0) {
    return Status(StatusCode::kUnparsablePayload, "journal " + path + " has no journal magic");
  }
  size_t offset = sizeof(kJournalMagic);
  const auto stop = [&](const std::string& why) {
    scan.problem = "journal " + path + ": " + why + " at offset " + std::to_string(offset) +
                   "; the " + std::to_string(data.size() - offset) + " bytes from there are cut";
  };
  while (offset < data.size()) {
    if (data.size() - offset < 8) {
      stop("a torn record header");
      break;
    }
    const uint32_t length = GetU32(data.data() + offset);
    if (length > kMaxJournalRecordBytes || data.size() - offset - 8 < length) {
      stop("a torn record (" + std::to_string(length) + " bytes announced)");
      break;
    }
    const std::string_view body(data.data() + offset + 8, length);
    if (GetU32(data.data() + offset + 4) != RecordCrc(data.data() + offset, body)) {
      stop("a record whose checksum does not match");
      break;
    }
    on_record(body);
    ++scan.records;
    offset += 8 + length;
  }
  scan.valid_bytes = offset;
  return scan;
}

Status CutJournal(const std::string& path, uint64_t valid_bytes) {
  if (::truncate(path.c_str(), static_cast<off_t>(valid_bytes)) != 0) {
    return {StatusCode::kUnavailable, "cannot cut " + path + ": " + std::strerror(errno)};
  }
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd >= 0) {
    ::fdatasync(fd);
    ::close(fd);
  }
  return Status::Ok();
}

}  // namespace paintbrush::persist
