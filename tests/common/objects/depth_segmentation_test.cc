#include "common/objects/depth_segmentation.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/common/objects/test_scenes.h"

namespace paintbrush::objects {
namespace {

using testing::SceneBuilder;

std::vector<Detection> Doors(const LevelCloud& cloud) {
  Result<DepthSegmentation> detector = DepthSegmentation::Create({});
  EXPECT_TRUE(detector.ok()) << detector.status().ToString();
  return detector.ok() ? detector->Detect(cloud) : std::vector<Detection>{};
}

// An open door 2.5 m ahead: exactly one door, at the opening's centre.
TEST(DepthSegmentationTest, FindsAnOpenDoorAtTheOpeningsCentre) {
  for (double width : {0.93, 0.95, 0.97}) {
    SceneBuilder scene;
    scene.DoorWall(2.5, 0.4, width, /*open=*/true);
    const std::vector<Detection> doors = Doors(scene.Scan());
    ASSERT_EQ(doors.size(), 1u) << "width " << width;
    EXPECT_EQ(doors[0].label, "door");
    EXPECT_LT((doors[0].position_S - Eigen::Vector2f(2.5f, 0.4f)).norm(), 0.08)
        << doors[0].position_S.transpose();
    EXPECT_NEAR(doors[0].width_m, width, 0.03);
  }
}

// A closed leaf 3 cm behind the wall's faces has no depth profile at Dmax = 50 cm: the wall,
// the leaf and the wall are one cluster, so the paper's method finds no door there (and must
// not invent one); the same wall with the leaf open has its door.
TEST(DepthSegmentationTest, ClosedFlushDoorIsNoGap) {
  SceneBuilder closed;
  closed.DoorWall(2.5, 0.4, 0.95, /*open=*/false);
  EXPECT_TRUE(Doors(closed.Scan()).empty());
  SceneBuilder open;
  open.DoorWall(2.5, 0.4, 0.95, /*open=*/true);
  EXPECT_EQ(Doors(open.Scan()).size(), 1u);
}

// Doors seen at an angle, to the left and behind the sensor: found at the opening's centre.
TEST(DepthSegmentationTest, FindsDoorsAtAnAngle) {
  for (double centre_y : {-1.5, 1.5}) {
    SceneBuilder scene;
    scene.DoorWall(2.0, centre_y, 0.95, /*open=*/true);
    const std::vector<Detection> doors = Doors(scene.Scan());
    ASSERT_EQ(doors.size(), 1u) << centre_y;
    EXPECT_LT((doors[0].position_S - Eigen::Vector2f(2.0f, centre_y)).norm(), 0.08)
        << doors[0].position_S.transpose();
  }
}

// Two desks 95 cm apart with a wall 1.5 m behind them: the gap has the depth profile of a
// doorway, but its ends stop at desk height where the sensor sees higher, so it is no door.
TEST(DepthSegmentationTest, GapBetweenDesksIsNoDoor) {
  SceneBuilder scene;
  scene.Desk({3.0, -0.475 - 0.7});
  scene.Desk({3.0, 0.475 + 0.7});
  scene.Wall(4.5);
  const LevelCloud cloud = scene.Scan();
  ASSERT_GT(cloud.points.size(), 10000u);
  EXPECT_TRUE(Doors(cloud).empty());
  proto::DepthSegmentationOptions no_check;
  no_check.set_jamb_min_height_m(0);
  Result<DepthSegmentation> detector = DepthSegmentation::Create(no_check);
  ASSERT_TRUE(detector.ok());
  EXPECT_EQ(detector->Detect(cloud).size(), 1u);  // without the check it would be one
}

TEST(DepthSegmentationTest, DegenerateCloudsGiveNothing) {
  EXPECT_TRUE(Doors(LevelCloud{}).empty());
  std::vector<Eigen::Vector3f> ring;  // a single ring round a 3 m circle: one cluster
  for (int i = 0; i < 1800; ++i) {
    const double a = i * 0.2 * M_PI / 180;
    ring.push_back(Eigen::Vector3f(3 * std::cos(a), 3 * std::sin(a), 0.5f));
  }
  EXPECT_TRUE(Doors(MakeLevelCloud(ring, 0.4f)).empty());
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// A wall ending 95 cm from a chair, with a wall far behind: the gap has a door's width and depth
// profile and, this near, the chair rises as high as the sensor sees; but a chair is no wall end
// (its cluster is shorter than jamb_min_length_m), so it is no door. Without the check, one.
TEST(DepthSegmentationTest, GapBetweenWallAndChairIsNoDoor) {
  testing::SceneBuilder scene;
  scene.HalfWall(1.8, 0.0);
  scene.Chair(client::sim::kOfficeChairStarBase, {1.8, 0.95 + 0.24}, 0.5 * M_PI);
  scene.Wall(4.5);
  const LevelCloud cloud = scene.Scan();
  EXPECT_TRUE(Doors(cloud).empty());
  proto::DepthSegmentationOptions no_check;
  no_check.set_jamb_min_length_m(0);
  Result<DepthSegmentation> detector = DepthSegmentation::Create(no_check);
  ASSERT_TRUE(detector.ok());
  EXPECT_EQ(detector->Detect(cloud).size(), 1u);
}

// Inside a room, an open leaf seen nearly edge on from its opening side: its free edge and the
// wall beside the hinge, seen just past that edge, are a leaf's width apart with nothing between,
// a gap that runs along the line of sight. A doorway is seen across, so it is no door (the
// doorway itself still is). Without the check (0), a door halfway along the leaf.
TEST(DepthSegmentationTest, OpenLeafSeenEdgeOnIsNoDoor) {
  SceneBuilder scene;
  const double width = 0.96, hinge_y = 0.1;
  scene.DoorWall(-2.2, hinge_y - 0.5 * width, width, /*open=*/true);
  const LevelCloud cloud = scene.Scan();
  const Eigen::Vector2f pocket(-1.68f, 0.14f);  // between the leaf's edge and the wall
  auto near_pocket = [&](const std::vector<Detection>& found) {
    int count = 0;
    for (const Detection& d : found) count += (d.position_S - pocket).norm() < 0.2f;
    return count;
  };
  const std::vector<Detection> found = Doors(cloud);
  EXPECT_EQ(near_pocket(found), 0);
  ASSERT_EQ(found.size(), 1u) << "the doorway itself, seen across";
  EXPECT_LT((found[0].position_S - Eigen::Vector2f(-2.2f, hinge_y - 0.5 * width)).norm(), 0.15);
  proto::DepthSegmentationOptions no_check;
  no_check.set_min_view_angle_deg(0);
  Result<DepthSegmentation> detector = DepthSegmentation::Create(no_check);
  ASSERT_TRUE(detector.ok());
  const std::vector<Detection> found0 = detector->Detect(cloud);
  EXPECT_EQ(near_pocket(found0), 1);
}

// A desk's front corner 95 cm from a wall's end, seen so that the desk's end is hidden: past the
// corner the sensor sees the wall behind the desk, which rises to the ceiling but is no part of
// the desk; the desk stops at 0.75 m, so the gap is no doorway.
TEST(DepthSegmentationTest, GapBetweenDeskCornerAndWallEndIsNoDoor) {
  SceneBuilder scene;
  scene.Desk({3.0, -0.3 + 0.7});  // its end at y = -0.3, turned away from the sensor
  scene.HalfWall(3.3, -0.3 - std::sqrt(0.95 * 0.95 - 0.6 * 0.6));
  scene.Wall(4.5);
  const LevelCloud cloud = scene.Scan();
  ASSERT_GT(cloud.points.size(), 10000u);
  EXPECT_TRUE(Doors(cloud).empty());
  proto::DepthSegmentationOptions no_check;
  no_check.set_jamb_min_height_m(0);
  Result<DepthSegmentation> detector = DepthSegmentation::Create(no_check);
  ASSERT_TRUE(detector.ok());
  EXPECT_EQ(detector->Detect(cloud).size(), 1u);  // the gap has a doorway's width and depth
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// A door the sensor is about to pass, 30 cm before the wall's face: its jambs lie 116° apart,
// past the right angle a gap of OWmax can span from an end farther than OWmax. Found at the
// opening's centre.
TEST(DepthSegmentationTest, FindsADoorwayTheSensorIsAboutToPass) {
  testing::SceneBuilder scene;
  scene.DoorWall(0.35, 0.0, 0.95, /*open=*/true);
  const std::vector<Detection> doors = Doors(scene.Scan());
  ASSERT_EQ(doors.size(), 1u);
  EXPECT_LT((doors[0].position_S - Eigen::Vector2f(0.35f, 0.0f)).norm(), 0.08)
      << doors[0].position_S.transpose();
}

// With the eval's 3 cm range noise the nearest of a step's returns lies about 5 cm short of the
// wall; the door is placed by its ends' mean range, in its opening (not in front of it).
TEST(DepthSegmentationTest, NoisyRangesKeepTheDoorInItsOpening) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    testing::SceneBuilder scene;
    scene.DoorWall(2.5, 0.4, 0.95, /*open=*/true);
    const std::vector<Detection> doors = Doors(scene.Scan(0.03, seed));
    ASSERT_EQ(doors.size(), 1u) << "seed " << seed;
    EXPECT_LT((doors[0].position_S - Eigen::Vector2f(2.5f, 0.4f)).norm(), 0.07)
        << "seed " << seed << ": " << doors[0].position_S.transpose();
  }
}

// Hand-built clouds: one column of returns (heights 0.2 to 1.8 m, sensor 0.4 m up) per 0.1°
// step where a ray at that azimuth meets the vertical plane x = `x`, for azimuths [from, to).
void AddWallSteps(double x, double from_deg, double to_deg, std::vector<Eigen::Vector3f>* points,
                  float top_m = 1.8f) {
  for (double az = from_deg + 0.05; az < to_deg; az += 0.1) {
    const double a = az * M_PI / 180;
    const Eigen::Vector2f xy(static_cast<float>(x), static_cast<float>(x * std::tan(a)));
    for (float h = 0.2f; h <= top_m + 1e-3f; h += 0.2f)
      points->emplace_back(xy.x(), xy.y(), h - 0.4f);
  }
}

double AzimuthDeg(double x, double y) { return std::atan2(y, x) * 180 / M_PI; }

// A doorway 3 m ahead (y from -0.475 to 0.475, a wall 3 m behind) where the ray grazing one
// jamb's corner reaches the wall behind: the corner's step is cut off from its wall by that one
// stray return. The corner still belongs to the wall (jamb_min_length_m), so the door is found.
TEST(DepthSegmentationTest, StrayPastAJambCornerKeepsItsWall) {
  std::vector<Eigen::Vector3f> points;
  const double corner = AzimuthDeg(3, 0.476);
  AddWallSteps(3, AzimuthDeg(3, -3), AzimuthDeg(3, -0.475), &points);   // wall A to its jamb
  AddWallSteps(6, AzimuthDeg(3, -0.475) + 0.1, corner - 0.1, &points);  // seen through
  AddWallSteps(3, corner - 0.1, corner, &points);                       // the corner's step
  AddWallSteps(6, corner, corner + 0.1, &points);                       // the stray behind
  AddWallSteps(3, corner + 0.1, AzimuthDeg(3, 3), &points);             // wall B on
  const std::vector<Detection> doors = Doors(MakeLevelCloud(points, 0.4f));
  ASSERT_EQ(doors.size(), 1u);
  EXPECT_LT((doors[0].position_S - Eigen::Vector2f(3.0f, 0.0f)).norm(), 0.03)
      << doors[0].position_S.transpose();
}

// A doorway 0.8 m ahead whose jambs' corner steps hold only the low rings' returns (the rest
// passed the edge): a few centimetres into each wall the jamb rises to the ceiling, so it is
// one, although the two steps either side of the corner are low.
TEST(DepthSegmentationTest, JambSeenLowAtItsCornerStepsIsStillAJamb) {
  std::vector<Eigen::Vector3f> points;
  const double a = AzimuthDeg(0.8, -0.475), b = AzimuthDeg(0.8, 0.475);
  AddWallSteps(0.8, -80, a - 0.5, &points);
  AddWallSteps(0.8, a - 0.5, a, &points, 0.4f);
  AddWallSteps(4, a + 0.1, b - 0.1, &points);
  AddWallSteps(0.8, b, b + 0.5, &points, 0.4f);
  AddWallSteps(0.8, b + 0.5, 80, &points);
  const std::vector<Detection> doors = Doors(MakeLevelCloud(points, 0.4f));
  ASSERT_EQ(doors.size(), 1u);
  EXPECT_LT((doors[0].position_S - Eigen::Vector2f(0.8f, 0.0f)).norm(), 0.03)
      << doors[0].position_S.transpose();
}

}  // namespace
}  // namespace paintbrush::objects
