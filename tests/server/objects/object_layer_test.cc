#include "server/objects/object_layer.h"

#include <gtest/gtest.h>

#include "common/objects/detector_options.h"

namespace paintbrush::server {
namespace {

objects::Detection At(const std::string& label, float x, float y, bool top = false) {
  objects::Detection d;
  d.label = label;
  d.position_S = {x, y};
  d.top_layer_hit = top;
  return d;
}

proto::ObjectLayerOptions Options() { return objects::DefaultObjectsOptions().layer(); }

Eigen::Isometry3d Pose(double x, double y, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0.4);
  return T;
}

constexpr int64_t kScanNs = 200'000'000;  // 5 Hz

// A door seen from three poses lands at one map position; it enters the layer at min_hits.
TEST(ObjectLayerTest, MergesStaticDetectionsFromMovingPoses) {
  ObjectLayer layer(Options());
  const Eigen::Vector2d door_W(5.0, 2.0);
  const Eigen::Isometry3d poses[] = {Pose(0, 0, 0), Pose(1, 0, 0.3), Pose(2, 1, -0.5)};
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(layer.Objects().empty() || k >= 3);
    const Eigen::Vector3d p_S = poses[k].inverse() * Eigen::Vector3d(door_W.x(), door_W.y(), 0.4);
    // 2 cm of alternating error: merged, not new objects.
    layer.AddDetections({At("door", p_S.x() + (k % 2 ? 0.02f : -0.02f), p_S.y())}, poses[k],
                        (k + 1) * kScanNs);
  }
  const std::vector<LayerObject> objects = layer.Objects();
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0].label, "door");
  EXPECT_EQ(objects[0].hits, 3);
  EXPECT_LT((objects[0].position_W - door_W).norm(), 0.02);
}

// A walking person keeps one track id; an unrelated person far away gets another; tracks
// vanish after the timeout.
TEST(ObjectLayerTest, TracksMovingPeople) {
  ObjectLayer layer(Options());
  uint32_t id = 0;
  for (int k = 0; k < 10; ++k) {
    const float x = 1.0f + 1.2f * 0.2f * k;  // 1.2 m/s
    layer.AddDetections({At("person", x, 0.0f), At("person", -6.0f, 3.0f)}, Pose(0, 0, 0),
                        (k + 1) * kScanNs);
    const std::vector<LayerObject> people = layer.Within("person", {x, 0.0}, 0.1);
    ASSERT_EQ(people.size(), 1u) << k;
    if (k == 0) id = people[0].id;
    EXPECT_EQ(people[0].id, id);
  }
  const std::optional<LayerObject> walker = layer.Nearest("person", {3.0, 0.0});
  ASSERT_TRUE(walker.has_value());
  EXPECT_NEAR(walker->velocity_W.x(), 1.2, 0.05);
  EXPECT_EQ(layer.Objects().size(), 2u);
  EXPECT_TRUE(layer.Objects(11 * kScanNs + 2'000'000'000).empty());
}

// A rise over a known chair marks it occupied; on an unknown spot it is no chair at all.
TEST(ObjectLayerTest, RiseOverAKnownChairMeansSomeoneSits) {
  ObjectLayer layer(Options());
  for (int k = 1; k <= 3; ++k)
    layer.AddDetections({At("chair", 2.3f, 0)}, Pose(0, 0, 0), k * kScanNs);
  layer.AddDetections({At("chair", 2.3f, 0, true), At("chair", 0, 2.3f, true)}, Pose(0, 0, 0),
                      4 * kScanNs);
  const std::vector<LayerObject> chairs = layer.Within("chair", {0, 0}, 10);
  ASSERT_EQ(chairs.size(), 1u);
  EXPECT_TRUE(chairs[0].occupied);
  layer.AddDetections({At("chair", 2.3f, 0)}, Pose(0, 0, 0), 5 * kScanNs);
  EXPECT_FALSE(layer.Within("chair", {0, 0}, 10)[0].occupied);
}

// Queries: nearest of a class, and objects of a class within a radius, nearest first.
TEST(ObjectLayerTest, AnswersNearestAndWithin) {
  ObjectLayer layer(Options());
  for (int k = 1; k <= 3; ++k) {
    layer.AddDetections({At("door", 3, 0), At("door", -1, 1), At("chair", 1, 0)}, Pose(0, 0, 0),
                        k * kScanNs);
  }
  const std::optional<LayerObject> door = layer.Nearest("door", {0, 0});
  ASSERT_TRUE(door.has_value());
  EXPECT_NEAR(door->position_W.x(), -1, 1e-6);
  const std::vector<LayerObject> doors = layer.Within("door", {0, 0}, 5);
  ASSERT_EQ(doors.size(), 2u);
  EXPECT_LT((doors[0].position_W - Eigen::Vector2d(-1, 1)).norm(), 1e-6);
  EXPECT_TRUE(layer.Within("door", {0, 0}, 1.0).empty());
  EXPECT_FALSE(layer.Nearest("person", {0, 0}).has_value());
}

}  // namespace
}  // namespace paintbrush::server

namespace paintbrush::server {
namespace {

// A cloud in the level sensor frame (sensor 0.4 m up): a 40 cm wide patch across the line of
// sight along +x at `x`, from `bottom` to `top` above the floor, 1 cm apart.
objects::LevelCloud Patch(float x, float bottom, float top) {
  std::vector<Eigen::Vector3f> points;
  for (float y = -0.2f; y <= 0.2f; y += 0.01f) {
    for (float h = bottom; h <= top; h += 0.1f) points.push_back({x, y, h - 0.4f});
  }
  return objects::MakeLevelCloud(points, 0.4f);
}

objects::LevelCloud Merge(const objects::LevelCloud& a, const objects::LevelCloud& b) {
  objects::LevelCloud out = a;
  out.points.insert(out.points.end(), b.points.begin(), b.points.end());
  return out;
}

// Confidence grows with each sighting, towards 1.
TEST(ObjectLayerTest, ConfidenceGrowsWithSightings) {
  ObjectLayer layer(Options());
  float previous = 0;
  for (int k = 1; k <= 5; ++k) {
    layer.AddScan({At("chair", 3, 0)}, Pose(0, 0, 0), k * kScanNs, Patch(3, 0.1f, 0.9f));
    const std::vector<LayerObject> all = layer.Objects();
    if (k < 3) {
      EXPECT_TRUE(all.empty()) << k;  // min_hits
      continue;
    }
    ASSERT_EQ(all.size(), 1u);
    EXPECT_GT(all[0].confidence, previous);
    EXPECT_LT(all[0].confidence, 1.0f);
    previous = all[0].confidence;
  }
}

// A chair once seen, then its place seen through (the wall behind it shows) scan after scan:
// it leaves the layer. The same place hidden behind something nearer keeps it.
TEST(ObjectLayerTest, ChairWhosePlaceShowsEmptyLeaves) {
  for (bool hidden : {false, true}) {
    ObjectLayer layer(Options());
    for (int k = 1; k <= 5; ++k) {
      layer.AddScan({At("chair", 3, 0)}, Pose(0, 0, 0), k * kScanNs,
                    Merge(Patch(3, 0.1f, 0.9f), Patch(5, 0.1f, 2.0f)));
    }
    ASSERT_EQ(layer.Objects().size(), 1u);
    const objects::LevelCloud empty =
        hidden ? Merge(Patch(1.5f, 0.1f, 2.0f), Patch(5, 0.1f, 2.0f)) : Patch(5, 0.1f, 2.0f);
    for (int k = 6; k <= 30; ++k) layer.AddScan({}, Pose(0, 0, 0), k * kScanNs, empty);
    EXPECT_EQ(layer.Objects().size(), hidden ? 1u : 0u) << (hidden ? "hidden" : "seen through");
  }
}

// A door (an opening: the room seen through it) whose doorway then shows a surface (the leaf
// shut) leaves the layer; seen through again it stays.
TEST(ObjectLayerTest, DoorWhoseOpeningShutsLeaves) {
  for (bool shut : {true, false}) {
    ObjectLayer layer(Options());
    const objects::LevelCloud through = Patch(6, 0.1f, 2.0f);
    for (int k = 1; k <= 5; ++k)
      layer.AddScan({At("door", 3, 0)}, Pose(0, 0, 0), k * kScanNs, through);
    ASSERT_EQ(layer.Objects().size(), 1u);
    for (int k = 6; k <= 30; ++k) {
      layer.AddScan({}, Pose(0, 0, 0), k * kScanNs, shut ? Patch(3, 0.1f, 2.0f) : through);
    }
    EXPECT_EQ(layer.Objects().size(), shut ? 0u : 1u) << (shut ? "shut" : "open");
  }
}

// A door seen from the corridor often, and now and then a "door" 35 cm in front of it (its jamb
// and someone standing beside it): two doorways cannot overlap, so only the one seen more is in
// the layer; the same for a chair and a detection 40 cm off it. Without min_spacing_m (0), both.
TEST(ObjectLayerTest, OfTwoObjectsTooCloseOnlyTheOneSeenMore) {
  for (double spacing : {0.5, 0.0}) {
    proto::ObjectLayerOptions options = Options();
    options.set_min_spacing_m(spacing);
    ObjectLayer layer(options);
    int64_t t = 0;
    for (int k = 0; k < 8; ++k) {
      layer.AddDetections({At("door", 3.0f, 0.0f), At("chair", 0.0f, 2.0f)}, Pose(0, 0, 0),
                          t += kScanNs);
    }
    for (int k = 0; k < 4; ++k) {
      layer.AddDetections({At("door", 2.65f, 0.0f), At("chair", 0.0f, 2.4f)}, Pose(0, 0, 0),
                          t += kScanNs);
    }
    std::vector<Eigen::Vector2d> doors, chairs;
    for (const LayerObject& o : layer.Objects()) {
      (o.label == "door" ? doors : chairs).push_back(o.position_W);
    }
    if (spacing > 0) {
      ASSERT_EQ(doors.size(), 1u);
      EXPECT_LT((doors[0] - Eigen::Vector2d(3.0, 0.0)).norm(), 0.01);
      ASSERT_EQ(chairs.size(), 1u);
      EXPECT_LT((chairs[0] - Eigen::Vector2d(0.0, 2.0)).norm(), 0.01);
    } else {
      EXPECT_EQ(doors.size(), 2u);
      EXPECT_EQ(chairs.size(), 2u);
    }
  }
}

}  // namespace
}  // namespace paintbrush::server
