#include "common/objects/height_segmentation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "tests/common/objects/test_scenes.h"

namespace paintbrush::objects {
namespace {

using testing::SceneBuilder;

std::vector<Detection> People(const LevelCloud& cloud,
                              const proto::HeightSegmentationOptions& options = {}) {
  Result<HeightSegmentation> detector = HeightSegmentation::Create(options);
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

// A person behind a desk: the desk fills the lower section in front of the legs, and the body
// is seen to rise over trunk_min_top_m, so the trunk alone is a person (at its centre). Without
// hidden_legs nobody is found.
TEST(HeightSegmentationTest, FindsPersonWithLegsHiddenBehindDesk) {
  proto::HeightSegmentationOptions legs_needed;
  legs_needed.set_hidden_legs(false);
  for (double distance : {4.0, 6.0}) {
    testing::SceneBuilder scene;
    const Eigen::Vector2d truth(distance, 0.2);
    scene.Person(truth, M_PI);
    scene.Desk({distance - 0.6, 0.2});
    const LevelCloud cloud = scene.Scan();
    const std::vector<Detection> people = People(cloud);
    ASSERT_EQ(people.size(), 1u) << distance << " m";
    EXPECT_EQ(people[0].parts, 0);
    EXPECT_LT((people[0].position_S.cast<double>() - truth).norm(), 0.1) << distance << " m";
    EXPECT_TRUE(People(cloud, legs_needed).empty()) << distance << " m";
  }
}

// A desk alone, and a swivel chair behind one, are not people: nothing over them rises to
// trunk_min_top_m.
TEST(HeightSegmentationTest, ChairBehindDeskIsNoPerson) {
  for (double distance : {3.0, 4.0, 6.0}) {
    testing::SceneBuilder scene;
    scene.Chair(client::sim::kOfficeChairStarBase, {distance, 0.2}, 0.0);
    scene.Desk({distance - 0.7, 0.2});
    EXPECT_TRUE(People(scene.Scan()).empty()) << distance << " m";
  }
}

// People of the simulated office (seed 1) the detector finds within 30 cm of their truth, and
// its detections within 30 cm of a swivel chair with nobody within 30 cm of them.
struct OfficeScore {
  int people_found = 0;
  int chairs_taken = 0;
};

OfficeScore ScoreOffice(const std::vector<Detection>& people, const testing::OfficeView& view) {
  OfficeScore score;
  std::vector<Eigen::Vector2d> found;
  for (const Detection& d : people) {
    found.push_back(
        (view.T_W_S * Eigen::Vector3d(d.position_S.x(), d.position_S.y(), 0)).head<2>());
  }
  const auto near = [](const std::vector<Eigen::Vector2d>& points, const Eigen::Vector2d& p) {
    return std::any_of(points.begin(), points.end(),
                       [&](const Eigen::Vector2d& q) { return (q - p).norm() <= 0.3; });
  };
  std::vector<Eigen::Vector2d> persons, chairs;
  for (const client::sim::WorldObject& o : view.scene.world.objects()) {
    if (o.class_id == client::sim::kOfficePerson) persons.push_back(o.centre_W.head<2>());
    if (o.class_id == client::sim::kOfficeChairStarBase) chairs.push_back(o.centre_W.head<2>());
  }
  for (const Eigen::Vector2d& p : persons) score.people_found += near(found, p);
  for (const Eigen::Vector2d& p : found) score.chairs_taken += near(chairs, p) && !near(persons, p);
  return score;
}

// The office scores of scans [first, last] of the objects eval's walk, with `base` options (the
// defaults where unset) and with `changed` ones over them.
std::pair<OfficeScore, OfficeScore> ScoreWalk(uint64_t first, uint64_t last,
                                              const proto::HeightSegmentationOptions& changed,
                                              const proto::HeightSegmentationOptions& base = {}) {
  proto::HeightSegmentationOptions both = base;
  both.MergeFrom(changed);
  std::pair<OfficeScore, OfficeScore> sum;
  for (uint64_t i = first; i <= last; ++i) {
    const testing::OfficeView view = testing::ScanOfficeWalk(i);
    const OfficeScore a = ScoreOffice(People(view.cloud, base), view);
    const OfficeScore b = ScoreOffice(People(view.cloud, both), view);
    sum.first.people_found += a.people_found;
    sum.first.chairs_taken += a.chairs_taken;
    sum.second.people_found += b.people_found;
    sum.second.chairs_taken += b.chairs_taken;
  }
  return sum;
}

// In the office (scans 105-110: the robot inside the first room with desks) swivel chairs at
// desks, seen from about 2.2 m, show their seat and back in the lower section as a pair of
// touching legs under a trunk the sensor cannot see over. Legs fill the section from the floor up;
// the chair's parts leave a gap. Without the check (0) they are people.
TEST(HeightSegmentationTest, OfficeChairAtDeskIsNoPerson) {
  proto::HeightSegmentationOptions unchecked;
  unchecked.set_leg_max_gap_rings(0);
  const auto [checked, plain] = ScoreWalk(105, 110, unchecked);
  EXPECT_EQ(checked.chairs_taken, 0);
  EXPECT_GE(plain.chairs_taken, 3);
}

// In the office corridor (scans 56-61: the robot just out of the first meeting room) a walker's
// hand hangs into the top of the lower section beside the legs, widening their cluster past
// leg_pair_max_width_m; below leg_core_top_m the legs show alone. Off (0), fewer people are found.
TEST(HeightSegmentationTest, OfficeHandsBesideTheLegsDoNotHideThem) {
  proto::HeightSegmentationOptions no_core;
  no_core.set_leg_core_top_m(0);
  const auto [core, plain] = ScoreWalk(56, 61, no_core);
  EXPECT_GT(core.people_found, plain.people_found);
}

// In the office corridor (scans 1251-1254: the robot out of the first meeting room again, a lap
// later), seen side on, a person's near arm stands more than Dmax in front of the torso and
// splits the higher section into pieces narrower than HSmin; taken together they are the trunk.
// Without trunk_merge_gap_m (0) fewer people are found. (At the leg_match_radius_m of 0.2 these
// scans were picked with: at 0.25 the legs' match finds some of them another way.)
TEST(HeightSegmentationTest, OfficeArmInFrontOfTorsoDoesNotSplitTrunk) {
  proto::HeightSegmentationOptions no_merge, radius;
  no_merge.set_trunk_merge_gap_m(0);
  radius.set_leg_match_radius_m(0.2);
  const auto [merged, plain] = ScoreWalk(1251, 1254, no_merge, radius);
  EXPECT_GT(merged.people_found, plain.people_found);
}

// In the office (scans 1519-1532: the robot in a meeting room, a walker passing the doorway seen
// obliquely) the walker's arms swing out beside the torso and widen the higher section's cluster
// past HSmax; above trunk_core_bottom_m the arms hang close and the trunk shows. Off (0), fewer
// people are found.
TEST(HeightSegmentationTest, OfficeSwingingArmsDoNotWidenTheTrunk) {
  proto::HeightSegmentationOptions no_core;
  no_core.set_trunk_core_bottom_m(0);
  const auto [core, plain] = ScoreWalk(1519, 1532, no_core);
  EXPECT_GE(core.people_found, plain.people_found + 3);
  EXPECT_EQ(core.chairs_taken, 0);
}

// In the office (scans 67, 189, 862, 1214 and 1306 of the walk) a walker mid-stride has the
// legs' centroid more than 0.2 m from the trunk's; within leg_match_radius_m (0.25) it still
// belongs to it. At 0.2 fewer people are found.
TEST(HeightSegmentationTest, OfficeLegsMidStrideStillMatchTheTrunk) {
  proto::HeightSegmentationOptions narrow;
  narrow.set_leg_match_radius_m(0.2);
  int wide_found = 0, narrow_found = 0, chairs_taken = 0;
  for (uint64_t scan : {67, 189, 862, 1214, 1306}) {
    const auto [wide, plain] = ScoreWalk(scan, scan, narrow);
    wide_found += wide.people_found;
    narrow_found += plain.people_found;
    chairs_taken += wide.chairs_taken;
  }
  EXPECT_GE(wide_found, narrow_found + 4);
  EXPECT_EQ(chairs_taken, 0);
}

}  // namespace
}  // namespace paintbrush::objects
