// Text commands (the stand-in for voice) become the Command messages the server takes; strokes
// become stroke commands with every point and stamp.
#include "client/commands.h"

#include <gtest/gtest.h>

namespace paintbrush::client {
namespace {

proto::Command Parsed(const std::string& text) {
  Result<proto::Command> c = ParseTextCommand(text);
  EXPECT_TRUE(c.ok()) << text << ": " << c.status().ToString();
  return c.ok() ? *c : proto::Command();
}

TEST(TextCommandTest, LabelsTheLatestOrANamedStroke) {
  proto::Command c = Parsed("label tree");
  ASSERT_TRUE(c.has_label());
  EXPECT_EQ(c.label().stroke_id(), 0u);  // the latest stroke
  EXPECT_EQ(c.label().class_name(), "tree");
  c = Parsed("  Label stroke 12 as Traffic  Light ");
  EXPECT_EQ(c.label().stroke_id(), 12u);
  EXPECT_EQ(c.label().class_name(), "traffic light");
  c = Parsed("this is a bin");
  EXPECT_EQ(c.label().stroke_id(), 0u);
  EXPECT_EQ(c.label().class_name(), "bin");
  EXPECT_EQ(DescribeCommand(Parsed("label stroke 3 as tree")), "label stroke 3 as tree");
}

TEST(TextCommandTest, ModesViewsAndRenames) {
  EXPECT_EQ(Parsed("train").mode().mode(), proto::TRAIN);
  EXPECT_EQ(Parsed("TEST").mode().mode(), proto::TEST);
  EXPECT_EQ(Parsed("always on").mode().mode(), proto::ALWAYS_ON);
  EXPECT_EQ(Parsed("mode annotate").mode().mode(), proto::ANNOTATE);
  EXPECT_EQ(Parsed("mode always-on").mode().mode(), proto::ALWAYS_ON);
  EXPECT_EQ(DescribeCommand(Parsed("always on")), "mode always-on");
  proto::Command c = Parsed("highlight door, zebra crossing and footpath");
  ASSERT_TRUE(c.has_view());
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_HIGHLIGHT);
  ASSERT_EQ(c.view().highlight_classes_size(), 3);
  EXPECT_EQ(c.view().highlight_classes(0), "door");
  EXPECT_EQ(c.view().highlight_classes(1), "zebra crossing");
  EXPECT_EQ(c.view().highlight_classes(2), "footpath");
  EXPECT_EQ(Parsed("show labels").view().content(), proto::VIEW_CONTENT_LABELS);
  EXPECT_EQ(Parsed("show color").view().content(), proto::VIEW_CONTENT_COLOUR);
  c = Parsed("rename three to tree");
  EXPECT_EQ(c.rename().from(), "three");
  EXPECT_EQ(c.rename().to(), "tree");
}

TEST(TextCommandTest, LowVisionViews) {
  proto::Command c = Parsed("show depth");
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  EXPECT_EQ(c.view().far_m(), 0.0f);
  c = Parsed("show depth from 0.5 to 8");
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  EXPECT_FLOAT_EQ(c.view().near_m(), 0.5f);
  EXPECT_FLOAT_EQ(c.view().far_m(), 8.0f);
  c = Parsed("highlight what I point at");
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_HIGHLIGHT);
  EXPECT_TRUE(c.view().highlight_at_laser());
  EXPECT_TRUE(c.view().highlight_classes().empty());
  c = Parsed("highlight door and bin with depth from 1 to 6");
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_HIGHLIGHT_DEPTH);
  ASSERT_EQ(c.view().highlight_classes_size(), 2);
  EXPECT_EQ(c.view().highlight_classes(1), "bin");
  EXPECT_FLOAT_EQ(c.view().far_m(), 6.0f);
  c = Parsed("highlight pointed with depth");
  EXPECT_EQ(c.view().content(), proto::VIEW_CONTENT_HIGHLIGHT_DEPTH);
  EXPECT_TRUE(c.view().highlight_at_laser());
  for (const char* bad : {"show depth from 1", "show depth from a to b", "highlight with depth"}) {
    EXPECT_EQ(ParseTextCommand(bad).status().code(), StatusCode::kInvalidArgument) << bad;
  }
}

TEST(TextCommandTest, ObjectLayerQueries) {
  proto::Command c = Parsed("nearest door");
  ASSERT_TRUE(c.has_query());
  ASSERT_TRUE(c.query().has_nearest());
  EXPECT_EQ(c.query().nearest().class_name(), "door");
  EXPECT_EQ(c.query().nearest().member(), "");  // the sender
  c = Parsed("Nearest door to glasses-1");
  EXPECT_EQ(c.query().nearest().class_name(), "door");
  EXPECT_EQ(c.query().nearest().member(), "glasses-1");
  EXPECT_EQ(DescribeCommand(c), "nearest door to glasses-1");
  c = Parsed("objects of class chair within 2.5 metres of robot-1");
  ASSERT_TRUE(c.query().has_within());
  EXPECT_EQ(c.query().within().class_name(), "chair");
  EXPECT_DOUBLE_EQ(c.query().within().radius_m(), 2.5);
  EXPECT_EQ(c.query().within().member(), "robot-1");
  c = Parsed("objects person within 4 m");
  EXPECT_EQ(c.query().within().class_name(), "person");
  EXPECT_DOUBLE_EQ(c.query().within().radius_m(), 4.0);
  EXPECT_EQ(c.query().within().member(), "");
  EXPECT_EQ(DescribeCommand(c), "objects of class person within 4 m");
  for (const char* text :
       {"nearest", "nearest to glasses-1", "nearest door to", "objects door", "objects door within",
        "objects door within far", "objects within 3 m", "objects door within 3 m of"}) {
    Result<proto::Command> bad = ParseTextCommand(text);
    ASSERT_FALSE(bad.ok()) << text;
    EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument) << text;
  }
}

TEST(TextCommandTest, WhatIsNotUnderstoodIsAnErrorSayingWhy) {
  for (const char* text :
       {"", "   ", "fly away", "label", "label stroke x as tree", "label stroke 0 as tree",
        "highlight", "highlight ,", "show maps", "rename tree", "mode", "mode flying",
        "mode semantic_mode_unspecified"}) {
    Result<proto::Command> c = ParseTextCommand(text);
    ASSERT_FALSE(c.ok()) << text;
    EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument) << text;
    EXPECT_NE(c.status().message().find("command"), std::string::npos) << text;
  }
}

TEST(StrokeCommandTest, CarriesEveryPointStampAndTheGesture) {
  laser::PointerStroke stroke;
  stroke.gesture = laser::Gesture::kCircle;
  stroke.points = {{100, {1.0, 2.0, 3.0}}, {200, {1.5, 2.5, 3.5}}};
  const proto::Command c = StrokeCommand(stroke, 7, 0.05);
  ASSERT_TRUE(c.has_stroke());
  EXPECT_EQ(c.stroke().stroke_id(), 7u);
  EXPECT_FLOAT_EQ(c.stroke().brush_radius_m(), 0.05f);
  EXPECT_EQ(c.stroke().gesture(), laser::GestureName(laser::Gesture::kCircle));
  ASSERT_EQ(c.stroke().points_w_size(), 6);
  EXPECT_FLOAT_EQ(c.stroke().points_w(3), 1.5f);
  EXPECT_FLOAT_EQ(c.stroke().points_w(5), 3.5f);
  ASSERT_EQ(c.stroke().stamps_ns_size(), 2);
  EXPECT_EQ(c.stroke().stamps_ns(1), 200);
}

}  // namespace
}  // namespace paintbrush::client
