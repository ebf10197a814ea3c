// Class names are printed (legends, statistics, status messages): they must be safe to print.
// Printable characters of a known repertoire only, no control, bidirectional or zero-width code
// points, NFC (combining marks are refused: write the precomposed letter), at most 64 bytes; a
// refusal says why, and no message echoes an unsafe name as it came.
#include <string>

#include <gtest/gtest.h>

#include "server/semantics/label_store.h"

namespace paintbrush::semantics {
namespace {

// The refusal of `name` as a new class: INVALID_ARGUMENT whose message holds `why`.
void ExpectRefused(const std::string& name, const std::string& why) {
  ClassTable table;
  const Result<ClassId> id = table.FindOrCreate(name);
  ASSERT_FALSE(id.ok()) << "accepted: " << name;
  EXPECT_EQ(id.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(id.status().message().find(why), std::string::npos) << id.status().message();
  EXPECT_TRUE(table.Classes().empty());
  // The message itself is safe: printable ASCII only.
  for (unsigned char c : id.status().message()) {
    EXPECT_TRUE(c >= 0x20 && c < 0x7f) << "byte " << static_cast<int>(c) << " in message";
  }
}

TEST(ClassNameTest, UnsafeNamesAreRefusedSayingWhy) {
  ExpectRefused(std::string("tree\0x", 6), "control");
  ExpectRefused("tree\x1b[31m", "control");  // a terminal escape
  ExpectRefused("tree\x7f", "control");      // DEL
  ExpectRefused("tree\xc2\x85", "control");  // U+0085, a C1 control
  ExpectRefused(
      "\xe2\x80\xae"
      "eert",
      "bidirectional");  // U+202E RIGHT-TO-LEFT OVERRIDE
  ExpectRefused(
      "tr\xe2\x81\xa6"
      "ee",
      "bidirectional");  // U+2066 LEFT-TO-RIGHT ISOLATE
  ExpectRefused(
      "tr\xe2\x80\x8b"
      "ee",
      "zero-width");                                // U+200B ZERO WIDTH SPACE
  ExpectRefused("\xef\xbb\xbftree", "zero-width");  // U+FEFF, a byte order mark
  ExpectRefused("cafe\xcc\x81", "combining");       // e + U+0301: not NFC
  ExpectRefused("tree\xc0\xae", "UTF-8");           // an overlong encoding
  ExpectRefused("tree\xed\xa0\x80", "UTF-8");       // a surrogate
  ExpectRefused("tree\xff", "UTF-8");
  ExpectRefused(" tree", "space");
  ExpectRefused("tree ", "space");
  ExpectRefused(std::string(65, 'a'), "64 bytes");
  ExpectRefused("", "name");
  ExpectRefused("\xe2\x84\xab", "U+212B");  // ANGSTROM SIGN: NFC is U+00C5
}

TEST(ClassNameTest, PrintableNamesInNfcAreKept) {
  ClassTable table;
  for (const char* name : {"tree", "street lamp", "bin-2", "caf\xc3\xa9",       // café in NFC
                           "\xc3\x85ngstr\xc3\xb6m",                            // Ångström
                           "\xd0\xb4\xd0\xb5\xd1\x80\xd0\xb5\xd0\xb2\xd0\xbe",  // дерево
                           "\xce\xb4\xce\xad\xce\xbd\xcf\x84\xcf\x81\xce\xbf",  // δέντρο
                           "\xe6\x9c\xa8",                                      // 木
                           "\xe3\x81\x8d",                                      // き
                           "\xeb\x82\x98\xeb\xac\xb4"}) {                       // 나무
    const Result<ClassId> id = table.FindOrCreate(name);
    EXPECT_TRUE(id.ok()) << name << ": " << id.status().ToString();
  }
  EXPECT_EQ(table.Classes().size(), 10u);
}

TEST(ClassNameTest, RenamesAreCheckedAndMessagesNeverEchoUnsafeText) {
  ClassTable table;
  const ClassId id = table.FindOrCreate("tree").value();
  EXPECT_EQ(table
                .Rename(id,
                        "tr\xe2\x80\xae"
                        "ee")
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(table.Get(id)->name, "tree");
  const Result<ClassId> missing = table.Find("evil\x1b]0;title\x07");
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  for (unsigned char c : missing.status().message()) EXPECT_TRUE(c >= 0x20 && c < 0x7f);
}

}  // namespace
}  // namespace paintbrush::semantics
