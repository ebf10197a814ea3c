// The registry of frame sources: one table owns the kind names and the default; an unknown kind
// is refused naming every known one; the help text lists them all.
#include "client/sources/source_registry.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <string>

namespace paintbrush::client::sources {
namespace {

TEST(SourceRegistryTest, KindsHaveUniqueNamesAndTheDefaultIsOneOfThem) {
  std::set<std::string> names;
  for (const SourceKind& kind : SourceKinds()) {
    EXPECT_TRUE(names.insert(std::string(kind.name)).second) << kind.name;
    EXPECT_FALSE(kind.description.empty()) << kind.name;
    EXPECT_NE(kind.create, nullptr) << kind.name;
  }
  EXPECT_EQ(names, (std::set<std::string>{"street", "room", "7scenes", "sim_dataset"}));
  EXPECT_EQ(DefaultSourceKind(), SourceKinds().front().name);
  EXPECT_EQ(DefaultSourceKind(), "street");
}

TEST(SourceRegistryTest, UnknownKindIsInvalidArgumentNamingEveryKnownKind) {
  proto::SourceOptions options;
  options.set_kind("webcam");
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().code(), StatusCode::kInvalidArgument);
  const std::string& message = source.status().message();
  EXPECT_NE(message.find("\"webcam\""), std::string::npos) << message;
  for (const SourceKind& kind : SourceKinds()) {
    EXPECT_NE(message.find(std::string(kind.name)), std::string::npos) << message;
  }
  EXPECT_EQ(CheckSourceKind(options).message(), message);
  options.set_kind("");
  EXPECT_TRUE(CheckSourceKind(options).ok());
}

TEST(SourceRegistryTest, EmptyKindIsTheDefaultKind) {
  proto::SourceOptions options;
  options.set_width(64);
  options.set_height(48);
  options.set_focal_px(50);
  options.set_max_frames(1);
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_EQ((*source)->Describe().rfind(std::string(DefaultSourceKind()) + " ", 0), 0u)
      << (*source)->Describe();
}

TEST(SourceRegistryTest, HelpListsEveryKindOnItsOwnLineAndMarksTheDefault) {
  const std::string help = SourceKindsHelp("  ");
  size_t lines = 0;
  for (const SourceKind& kind : SourceKinds()) {
    const size_t at = help.find("  " + std::string(kind.name) + " ");
    ASSERT_NE(at, std::string::npos) << help;
    EXPECT_TRUE(at == 0 || help[at - 1] == '\n') << help;
    EXPECT_NE(help.find(std::string(kind.description)), std::string::npos) << help;
    ++lines;
  }
  EXPECT_EQ(static_cast<size_t>(std::count(help.begin(), help.end(), '\n')) + 1, lines);
  EXPECT_NE(help.find(std::string(DefaultSourceKind()) + " "), std::string::npos);
  EXPECT_NE(help.find("(default)"), std::string::npos) << help;
}

TEST(SourceRegistryTest, NegativeFrameRangeIsInvalidArgument) {
  proto::SourceOptions options;
  options.set_kind("room");
  options.set_first_frame(-1);
  EXPECT_EQ(CreateFrameSource(options).status().code(), StatusCode::kInvalidArgument);
  options.set_first_frame(0);
  options.set_max_frames(-1);
  EXPECT_EQ(CreateFrameSource(options).status().code(), StatusCode::kInvalidArgument);
}

// first_frame applies to every kind: the room's frame i is the same whether it starts there.
TEST(SourceRegistryTest, FirstFrameStartsTheRoomThere) {
  proto::SourceOptions options;
  options.set_kind("room");
  options.set_width(80);
  options.set_height(60);
  options.set_focal_px(65);
  options.set_max_frames(4);
  Result<std::unique_ptr<FrameSource>> from_zero = CreateFrameSource(options);
  options.set_first_frame(2);
  options.set_max_frames(2);
  Result<std::unique_ptr<FrameSource>> from_two = CreateFrameSource(options);
  ASSERT_TRUE(from_zero.ok() && from_two.ok());
  ASSERT_TRUE((*from_zero)->Next().ok() && (*from_zero)->Next().ok());
  for (uint64_t i = 2; i < 4; ++i) {
    Result<Frame> a = (*from_zero)->Next(), b = (*from_two)->Next();
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(b->index, i);
    EXPECT_EQ(a->stamp_ns, b->stamp_ns);
    EXPECT_TRUE(a->T_W_C_truth->matrix() == b->T_W_C_truth->matrix());
    EXPECT_EQ(cv::norm(a->depth_m, b->depth_m, cv::NORM_INF), 0.0);
  }
  EXPECT_FALSE((*from_two)->HasNext());
}

}  // namespace
}  // namespace paintbrush::client::sources
