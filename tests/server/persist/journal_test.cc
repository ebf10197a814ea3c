// The journal: records come back as written; a torn tail or a flipped byte ends the scan at the
// record before it, names the file and offset, and is cut; nothing after it is parsed.
#include "server/persist/journal.h"

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/persist/crc32c.h"
#include "server/persist/files.h"
#include "server/persist/snapshot_store.h"
#include "tests/temp_dir.h"

namespace paintbrush::persist {
namespace {

std::vector<std::string> Records() {
  std::vector<std::string> out;
  for (int i = 0; i < 50; ++i)
    out.push_back(std::string(static_cast<size_t>(i * 37 % 1000), 'a' + i % 26));
  out.push_back("");  // an empty body is a record too
  return out;
}

std::vector<std::string> Scan(const std::string& path, JournalScan* scan_out = nullptr) {
  std::vector<std::string> seen;
  Result<JournalScan> scan =
      ScanJournal(path, [&](std::string_view body) { seen.emplace_back(body); });
  EXPECT_TRUE(scan.ok()) << scan.status().ToString();
  if (scan_out && scan.ok()) *scan_out = *scan;
  return seen;
}

std::string WriteJournal(const testing::TempDir& dir, const std::vector<std::string>& records) {
  JournalWriter writer;
  EXPECT_TRUE(writer.Start(dir.path(), 3).ok());
  for (size_t i = 0; i < records.size(); ++i) {
    EXPECT_TRUE(writer.Append(records[i], i % 7 == 0).ok());
  }
  EXPECT_EQ(writer.records(), records.size());
  return JournalPath(dir.path(), 3);
}

TEST(Crc32cTest, MatchesTheStandardCheckValue) {
  EXPECT_EQ(Crc32c(std::string_view("123456789")), 0xE3069283u);
  EXPECT_EQ(Crc32c(std::string_view("")), 0u);
}

TEST(JournalTest, RoundTripsEveryRecordInOrder) {
  testing::TempDir dir("journal_round_trip");
  const std::vector<std::string> records = Records();
  const std::string path = WriteJournal(dir, records);
  JournalScan scan;
  EXPECT_EQ(Scan(path, &scan), records);
  EXPECT_TRUE(scan.problem.empty()) << scan.problem;
  EXPECT_EQ(scan.valid_bytes, scan.file_bytes);
  EXPECT_EQ(ListJournals(dir.path()), std::vector<uint64_t>{3});
}

TEST(JournalTest, TornTailIsCutAtTheLastWholeRecord) {
  testing::TempDir dir("journal_torn");
  const std::vector<std::string> records = Records();
  const std::string path = WriteJournal(dir, records);
  const uint64_t size = std::filesystem::file_size(path);
  // Cut in the middle of the last non-empty record (the empty one is 8 bytes, then this one).
  const uint64_t cut = size - 8 - records[records.size() - 2].size() / 2 - 3;
  std::filesystem::resize_file(path, cut);
  JournalScan scan;
  const std::vector<std::string> seen = Scan(path, &scan);
  ASSERT_EQ(seen.size(), records.size() - 2);
  EXPECT_TRUE(std::equal(seen.begin(), seen.end(), records.begin()));
  EXPECT_NE(scan.problem.find(path), std::string::npos) << scan.problem;
  EXPECT_NE(scan.problem.find("torn"), std::string::npos) << scan.problem;
  EXPECT_NE(scan.problem.find("offset " + std::to_string(scan.valid_bytes)), std::string::npos);
  EXPECT_LT(scan.valid_bytes, cut);
  ASSERT_TRUE(CutJournal(path, scan.valid_bytes).ok());
  EXPECT_EQ(std::filesystem::file_size(path), scan.valid_bytes);
  JournalScan again;
  EXPECT_EQ(Scan(path, &again).size(), records.size() - 2);
  EXPECT_TRUE(again.problem.empty());
}

TEST(JournalTest, FlippedByteIsRefusedByItsChecksum) {
  testing::TempDir dir("journal_flip");
  const std::vector<std::string> records = Records();
  const std::string path = WriteJournal(dir, records);
  // Flip one byte inside record 20's body: records 0..19 stay, nothing from 20 on is handed out.
  uint64_t offset = sizeof(kJournalMagic);
  for (int i = 0; i < 20; ++i) offset += 8 + records[static_cast<size_t>(i)].size();
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(static_cast<std::streamoff>(offset + 8 + 5));
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x40);
    f.seekp(static_cast<std::streamoff>(offset + 8 + 5));
    f.write(&c, 1);
  }
  JournalScan scan;
  const std::vector<std::string> seen = Scan(path, &scan);
  ASSERT_EQ(seen.size(), 20u);
  EXPECT_TRUE(std::equal(seen.begin(), seen.end(), records.begin()));
  EXPECT_EQ(scan.valid_bytes, offset);
  EXPECT_NE(scan.problem.find("checksum"), std::string::npos) << scan.problem;
  EXPECT_NE(scan.problem.find("offset " + std::to_string(offset)), std::string::npos);
}

TEST(JournalTest, FlippedLengthIsNeverReadAsData) {
  testing::TempDir dir("journal_length");
  const std::string path = WriteJournal(dir, {"first", "second record", "third"});
  {
    // The second record's length grows by one: its checksum (over the length too) fails.
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    const std::streamoff at = static_cast<std::streamoff>(sizeof(kJournalMagic) + 8 + 5);
    f.seekp(at);
    const char length = static_cast<char>(std::string("second record").size() + 1);
    f.write(&length, 1);
  }
  JournalScan scan;
  EXPECT_EQ(Scan(path, &scan), std::vector<std::string>{"first"});
  EXPECT_FALSE(scan.problem.empty());
}

TEST(JournalTest, ForeignFileIsRefused) {
  testing::TempDir dir("journal_foreign");
  ASSERT_TRUE(WriteFileDurably(dir.File("journal-00000001.log"), "not a journal").ok());
  Result<JournalScan> scan =
      ScanJournal(dir.File("journal-00000001.log"), [](std::string_view) { FAIL(); });
  EXPECT_EQ(scan.status().code(), StatusCode::kUnparsablePayload);
  EXPECT_EQ(ScanJournal(dir.File("missing.log"), [](std::string_view) {}).status().code(),
            StatusCode::kNotFound);
}

TEST(SnapshotStoreTest, WholeSnapshotLoadsAndADamagedOneIsRefused) {
  testing::TempDir dir("snapshot_store");
  SnapshotWriter writer;
  ASSERT_TRUE(writer.Begin(dir.path(), 4).ok());
  ASSERT_TRUE(writer.AddFile("a.bin", "alpha").ok());
  proto::SnapshotFile block;
  block.set_is_block(true);
  block.set_block_key(42);
  block.set_frames_in(7);
  ASSERT_TRUE(writer.AddFile("b.vdb", std::string(1000, 'b'), block).ok());
  // Not committed: no snapshot yet.
  EXPECT_TRUE(ListSnapshots(dir.path()).empty());
  proto::SnapshotManifest manifest;
  manifest.set_map_epoch(99);
  manifest.set_journal_from(4);
  ASSERT_TRUE(writer.Commit(manifest).ok());
  EXPECT_EQ(ListSnapshots(dir.path()), std::vector<uint64_t>{4});
  Result<LoadedSnapshot> loaded = LoadSnapshot(dir.path(), 4);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->manifest.map_epoch(), 99u);
  ASSERT_EQ(loaded->contents.size(), 2u);
  EXPECT_EQ(loaded->contents[0], "alpha");
  EXPECT_EQ(loaded->manifest.files(1).block_key(), 42u);
  EXPECT_EQ(loaded->manifest.files(1).frames_in(), 7u);
  // One flipped byte in a file: the snapshot is refused, naming the file.
  {
    std::fstream f(SnapshotPath(dir.path(), 4) + "/b.vdb",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(500);
    f.write("c", 1);
  }
  Result<LoadedSnapshot> damaged = LoadSnapshot(dir.path(), 4);
  EXPECT_EQ(damaged.status().code(), StatusCode::kUnparsablePayload);
  EXPECT_NE(damaged.status().message().find("b.vdb"), std::string::npos);
  // A missing manifest: not a snapshot.
  std::filesystem::remove(SnapshotPath(dir.path(), 4) + "/MANIFEST");
  EXPECT_FALSE(LoadSnapshot(dir.path(), 4).ok());
}

}  // namespace
}  // namespace paintbrush::persist
