#include "common/objects/angle_segmentation.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/common/objects/test_scenes.h"

namespace paintbrush::objects {
namespace {

using testing::SceneBuilder;
namespace sim = client::sim;

std::vector<Detection> Chairs(const LevelCloud& cloud, proto::AngleSegmentationOptions o = {}) {
  Result<AngleSegmentation> detector = AngleSegmentation::Create(o);
  EXPECT_TRUE(detector.ok()) << detector.status().ToString();
  return detector.ok() ? detector->Detect(cloud) : std::vector<Detection>{};
}

// Each chair type at the reference distance, in several orientations: exactly one chair, at the
// chair's centre (type 1 within 5 cm, its column is the centre; type 2 within 12 cm, the mean of
// the legs seen).
TEST(AngleSegmentationTest, FindsEachChairTypeAtTheReferenceDistance) {
  for (uint8_t type : {sim::kOfficeChairStarBase, sim::kOfficeChairFourLegs}) {
    for (double yaw : {M_PI, 0.75 * M_PI, 1.25 * M_PI}) {
      SceneBuilder scene;
      const Eigen::Vector2d truth(2.3 * std::cos(0.4), 2.3 * std::sin(0.4));
      scene.Chair(type, truth, 0.4 + yaw);
      const std::vector<Detection> chairs = Chairs(scene.Scan());
      ASSERT_EQ(chairs.size(), 1u) << "type " << int(type) << " yaw " << yaw;
      EXPECT_EQ(chairs[0].label, "chair");
      EXPECT_FALSE(chairs[0].top_layer_hit);
      const double bound = type == sim::kOfficeChairStarBase ? 0.05 : 0.12;
      EXPECT_LT((chairs[0].position_S.cast<double>() - truth).norm(), bound)
          << "type " << int(type) << " yaw " << yaw << ": " << chairs[0].position_S.transpose();
    }
  }
}

// Away from the reference distance the static D finds nothing; the dynamic D still finds
// the chair where a ring sees its legs and back.
TEST(AngleSegmentationTest, OnlyAtTheReferenceDistanceUnlessDynamic) {
  SceneBuilder scene;
  scene.Chair(sim::kOfficeChairStarBase, {3.4, 0.0}, M_PI);
  const LevelCloud cloud = scene.Scan();
  EXPECT_TRUE(Chairs(cloud).empty());
  SceneBuilder near;
  near.Chair(sim::kOfficeChairStarBase, {1.5, 0.0}, M_PI);
  EXPECT_TRUE(Chairs(near.Scan()).empty());
}

// A person is taller than a chair: at the reference distance the θh layer flags it.
TEST(AngleSegmentationTest, PersonIsNotAChair) {
  SceneBuilder scene;
  scene.Person({2.3, 0.0}, M_PI);
  for (const Detection& d : Chairs(scene.Scan())) EXPECT_TRUE(d.top_layer_hit);
}

TEST(AngleSegmentationTest, DegenerateCloudsGiveNothing) {
  EXPECT_TRUE(Chairs(LevelCloud{}).empty());
  std::vector<Eigen::Vector3f> ring;  // one ring at −5°, 2.3 m all round: legs but no back
  for (int i = 0; i < 1800; ++i) {
    const double a = i * 0.2 * M_PI / 180;
    ring.push_back(Eigen::Vector3f(2.3 * std::cos(a), 2.3 * std::sin(a), -2.3 * std::tan(0.0873)));
  }
  EXPECT_TRUE(Chairs(MakeLevelCloud(ring, 0.4f)).empty());
}

TEST(AngleSegmentationTest, RejectsBadOptions) {
  proto::AngleSegmentationOptions o;
  o.set_back_angle_deg(20);  // above θh
  Result<AngleSegmentation> d = AngleSegmentation::Create(o);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("back_angle_deg"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// The dynamic D: away from the reference distance the angles follow the chair's distance, so a
// chair at 1.6 and 4.0 m (where VLP-16 rings lie within Vt of both followed angles) is found at
// its centre, where the static D finds nothing.
TEST(AngleSegmentationTest, DynamicDistanceFindsChairsAwayFromD) {
  proto::AngleSegmentationOptions dynamic;
  dynamic.set_dynamic_distance(true);
  Result<AngleSegmentation> detector = AngleSegmentation::Create(dynamic);
  ASSERT_TRUE(detector.ok());
  for (double distance : {1.6, 4.0}) {
    testing::SceneBuilder scene;
    const Eigen::Vector2d truth(distance, 0.2);
    scene.Chair(client::sim::kOfficeChairStarBase, truth, M_PI);
    const LevelCloud cloud = scene.Scan();
    EXPECT_TRUE(Chairs(cloud).empty()) << distance;
    const std::vector<Detection> chairs = detector->Detect(cloud);
    ASSERT_EQ(chairs.size(), 1u) << distance;
    EXPECT_LT((chairs[0].position_S.cast<double>() - truth).norm(), 0.08) << distance;
  }
}

// A type 1 chair seen from behind, nearer than D + tolerance: the θh ring meets the top of its
// back, which is farther from the centre than top_check_radius_m, so it is no rise.
TEST(AngleSegmentationTest, OwnBackIsNoRise) {
  testing::SceneBuilder scene;
  const Eigen::Vector2d truth(2.45, 0.0);
  scene.Chair(client::sim::kOfficeChairStarBase, truth, 0.0);  // back towards the sensor
  const std::vector<Detection> chairs = Chairs(scene.Scan());
  ASSERT_EQ(chairs.size(), 1u);
  EXPECT_FALSE(chairs[0].top_layer_hit);
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// Hand-built: a leg at (2.1, 0.5) on the θl ring and, 35 cm beyond it, a 30 cm "back" on the θm
// ring, with a traversable map blocked from x = `blocked_from` on (a table). Where the back lies
// in the blocked part it is the table's edge seen past a chair's leg, no chair's back: no chair.
// With the table beyond the back, one chair.
TEST(AngleSegmentationTest, BackWhereNothingCanStandIsNoChair) {
  const auto ring = [](double x, double half_width, double elevation_deg,
                       std::vector<Eigen::Vector3f>* points) {
    const double z = x * std::tan(elevation_deg * M_PI / 180);
    for (double y = 0.5 - half_width; y <= 0.5 + half_width + 1e-9; y += 0.003) {
      points->emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    }
  };
  std::vector<Eigen::Vector3f> points;
  ring(2.1, 0.02, -5, &points);
  ring(2.45, 0.15, 9, &points);
  const LevelCloud cloud = MakeLevelCloud(points, 0.4f);
  Result<AngleSegmentation> detector = AngleSegmentation::Create({});
  ASSERT_TRUE(detector.ok());
  ASSERT_EQ(detector->Detect(cloud).size(), 1u) << "no map";
  for (double blocked_from : {2.35, 2.6}) {
    TraversableMap map;
    map.origin_W = {-5, -5};
    map.width = map.height = 200;
    map.traversable.assign(200 * 200, 1);
    for (int y = 0; y < map.height; ++y) {
      for (int x = 0; x < map.width; ++x) {
        if (map.origin_W.x() + (x + 0.5) * map.resolution_m >= blocked_from)
          map.traversable[static_cast<size_t>(y) * map.width + x] = 0;
      }
    }
    const std::vector<Detection> chairs =
        detector->Detect(cloud, {Eigen::Isometry3d::Identity(), &map});
    EXPECT_EQ(chairs.size(), blocked_from < 2.45 ? 0u : 1u) << "blocked from " << blocked_from;
  }
}

}  // namespace
}  // namespace paintbrush::objects
