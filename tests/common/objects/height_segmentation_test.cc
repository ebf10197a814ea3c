#include "common/objects/height_segmentation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/common/objects/test_scenes.h"

namespace paintbrush::objects {
namespace {

using testing::SceneBuilder;

std::vector<Detection> People(const LevelCloud& cloud) {
  Result<HeightSegmentation> detector = HeightSegmentation::Create({});
  EXPECT_TRUE(detector.ok()) << detector.status().ToString();
  return detector.ok() ? detector->Detect(cloud) : std::vector<Detection>{};
}

// A person at 2, 4, 8 and 12 m, facing the sensor and side on: exactly one detection, at the
// body's centre.
TEST(HeightSegmentationTest, FindsOnePersonAtEachDistance) {
  for (double yaw : {M_PI, 0.5 * M_PI}) {
    for (double distance : {2.0, 4.0, 8.0, 12.0}) {
      SceneBuilder scene;
      const Eigen::Vector2d truth(distance, 0.5);
      scene.Person(truth, yaw);
      const std::vector<Detection> people = People(scene.Scan());
      ASSERT_EQ(people.size(), 1u) << "person at " << distance << " m, yaw " << yaw;
      EXPECT_EQ(people[0].label, "person");
      EXPECT_GE(people[0].parts, 1);
      EXPECT_LT((people[0].position_S.cast<double>() - truth).norm(), 0.1)
          << "at " << distance << " m, yaw " << yaw << ": " << people[0].position_S.transpose();
    }
  }
}

// Two people 3 m apart, seen at an angle: both found, each at its own place.
TEST(HeightSegmentationTest, FindsTwoPeopleApart) {
  SceneBuilder scene;
  const Eigen::Vector2d a(3.0, -1.5), b(-2.0, 2.5);
  scene.Person(a, 2.5);
  scene.Person(b, -0.7);
  const std::vector<Detection> people = People(scene.Scan());
  ASSERT_EQ(people.size(), 2u);
  for (const Eigen::Vector2d& truth : {a, b}) {
    double best = 1e9;
    for (const Detection& d : people) {
      best = std::min(best, (d.position_S.cast<double>() - truth).norm());
    }
    EXPECT_LT(best, 0.08) << truth.transpose();
  }
}

// Chairs are not people: no trunk over their legs.
TEST(HeightSegmentationTest, IgnoresChairsAndWalls) {
  SceneBuilder scene;
  scene.Chair(client::sim::kOfficeChairStarBase, {2.3, 0.0}, M_PI);
  scene.Chair(client::sim::kOfficeChairFourLegs, {0.0, 2.3}, -0.5 * M_PI);
  EXPECT_TRUE(People(scene.Scan()).empty());
}

TEST(HeightSegmentationTest, DegenerateCloudsGiveNothing) {
  EXPECT_TRUE(People(LevelCloud{}).empty());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<Eigen::Vector3f> nans(500, Eigen::Vector3f(nan, nan, nan));
  EXPECT_TRUE(MakeLevelCloud(nans, 0.4f).points.empty());
  EXPECT_TRUE(People(MakeLevelCloud(nans, 0.4f)).empty());
  // A single ring at the legs' height, all round at 3 m: no trunk, so no person.
  std::vector<Eigen::Vector3f> ring;
  for (int i = 0; i < 1800; ++i) {
    const double a = i * 0.2 * M_PI / 180;
    ring.push_back(Eigen::Vector3f(3 * std::cos(a), 3 * std::sin(a), 0.1f));
  }
  EXPECT_TRUE(People(MakeLevelCloud(ring, 0.4f)).empty());
  // One point.
  const std::vector<Eigen::Vector3f> one = {{2, 0, 0.5f}};
  EXPECT_TRUE(People(MakeLevelCloud(one, 0.4f)).empty());
}

TEST(HeightSegmentationTest, RejectsBadOptions) {
  proto::HeightSegmentationOptions o;
  o.set_ls_min_width_m(0.3);  // above ls_max_width_m
  Result<HeightSegmentation> d = HeightSegmentation::Create(o);
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(d.status().message().find("ls_min_width_m"), std::string::npos);
  o.Clear();
  o.set_horizontal_resolution_deg(0);
  EXPECT_FALSE(HeightSegmentation::Create(o).ok());
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// With a traversable map, a person where nobody can stand (here: a blocked square around them)
// is dropped and one on free floor is kept; the map is read in the map frame through T_W_S.
TEST(HeightSegmentationTest, TraversableMapDropsPeopleWhereNobodyStands) {
  testing::SceneBuilder scene;
  scene.Person({4.0, 0.5}, M_PI);
  const LevelCloud cloud = scene.Scan();
  TraversableMap map;
  map.origin_W = {0, 0};
  map.resolution_m = 0.1;
  map.width = 200;
  map.height = 200;
  map.traversable.assign(200 * 200, 1);
  DetectionContext context;
  context.T_W_S.translation() = Eigen::Vector3d(10, 10, 0.4);  // sensor at (10, 10) in W
  context.traversable = &map;
  Result<HeightSegmentation> detector = HeightSegmentation::Create({});
  ASSERT_TRUE(detector.ok());
  EXPECT_EQ(detector->Detect(cloud, context).size(), 1u);
  for (int y = 100; y < 110; ++y) {
    for (int x = 135; x < 145; ++x) map.traversable[y * 200 + x] = 0;  // around (14, 10.5)
  }
  EXPECT_TRUE(detector->Detect(cloud, context).empty());
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// Seen at an angle the two legs touch as one cluster wider than LSmax: it still counts as the
// pair the paper's match asks for (min_leg_clusters 2), and the person is found where it stands.
TEST(HeightSegmentationTest, LegsSeenTouchingCountAsAPair) {
  for (double yaw : {0.25 * M_PI, 0.75 * M_PI, 1.3 * M_PI}) {
    testing::SceneBuilder scene;
    const Eigen::Vector2d truth(4.0, -0.6);
    scene.Person(truth, yaw);
    const std::vector<Detection> people = People(scene.Scan());
    ASSERT_EQ(people.size(), 1u) << "yaw " << yaw;
    EXPECT_EQ(people[0].parts, 2);
    EXPECT_LT((people[0].position_S.cast<double>() - truth).norm(), 0.1) << yaw;
  }
}

// A swivel chair's back fills the higher section the way a trunk does, over a column and seat in
// the lower one; the body over it stops at the chair's height, below trunk_min_top_m, so it is
// no person from any side at 3-5 m.
TEST(HeightSegmentationTest, ChairBackIsNoTrunk) {
  for (double distance : {3.0, 4.0, 5.0}) {
    for (double yaw : {0.0, 0.5 * M_PI, M_PI, 1.5 * M_PI}) {
      testing::SceneBuilder scene;
      scene.Chair(client::sim::kOfficeChairStarBase, {distance, 0.3}, yaw);
      EXPECT_TRUE(People(scene.Scan()).empty()) << distance << " m, yaw " << yaw;
    }
  }
}

}  // namespace
}  // namespace paintbrush::objects
