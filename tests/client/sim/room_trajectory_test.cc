// The room's trajectory: clearance from every surface, walking speed, smoothness, held-out poses,
// and that the camera looks at the objects.
#include "client/sim/room_trajectory.h"

#include <gtest/gtest.h>

#include <map>
#include <set>

#include "client/sim/room_scene.h"
#include "client/sim/room_sequence.h"
#include "common/geometry.h"
#include "tests/workload.h"

namespace paintbrush::client {
namespace {

using sim::RoomCamera;
using sim::RoomSequence;

double AngleBetween(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
}

TEST(RoomTrajectory, KeepsHalfAMetreFromEverySurface) {
  for (uint32_t seed = 1; seed <= 10; ++seed) {
    const RoomTrajectory trajectory(seed);
    const RoomScene room(seed);
    double closest = 1e9;
    for (double t = 0; t < 2 * trajectory.LoopPeriodS(); t += 0.02) {
      closest = std::min(closest, room.SignedDistance(trajectory.PositionAt(t)));
    }
    for (int i = 0; i < 600; ++i) {
      closest = std::min(closest, room.SignedDistance(trajectory.HeldOutPose(i).translation()));
    }
    EXPECT_GE(closest, 0.5) << "seed " << seed;
  }
}

TEST(RoomTrajectory, WalksAtWalkingSpeedAndTurnsTheHeadSmoothly) {
  for (uint32_t seed : {1u, 2u, 3u, 77u}) {
    const RoomTrajectory trajectory(seed);
    double slowest = 1e9, fastest = 0, fastest_turn = 0, turned = 0;
    int samples = 0;
    const double h = 1e-3;
    for (double t = 0; t < 60; t += 0.05, ++samples) {
      const double speed =
          (trajectory.PositionAt(t + h) - trajectory.PositionAt(t - h)).norm() / (2 * h);
      slowest = std::min(slowest, speed);
      fastest = std::max(fastest, speed);
      const double turn =
          AngleBetween(trajectory.PoseAt(t - h), trajectory.PoseAt(t + h)) / (2 * h);
      fastest_turn = std::max(fastest_turn, turn);
      turned += turn;
    }
    EXPECT_GE(slowest, 0.5) << "seed " << seed;
    EXPECT_LE(fastest, 1.0) << "seed " << seed;
    EXPECT_LE(fastest_turn, 1.5) << "rad/s, seed " << seed;      // a head turn, not a whip
    EXPECT_GE(turned / samples, 0.2) << "rad/s, seed " << seed;  // but the head does turn
  }
}

TEST(RoomTrajectory, PosesAreRigidAndDeterministic) {
  const RoomTrajectory a(3), b(3), c(4);
  for (double t = 0; t < 30; t += 0.37) {
    EXPECT_TRUE(ValidateRigid(a.PoseAt(t), 1e-12).ok());
    EXPECT_TRUE(a.PoseAt(t).matrix() == b.PoseAt(t).matrix());
    EXPECT_GT((a.PositionAt(t) - c.PositionAt(t)).norm() + AngleBetween(a.PoseAt(t), c.PoseAt(t)),
              1e-3);
    EXPECT_TRUE(a.PositionAt(t) == a.PoseAt(t).translation());
  }
  // The path closes: the position repeats every loop.
  EXPECT_LT((a.PositionAt(1.0) - a.PositionAt(1.0 + a.LoopPeriodS())).norm(), 1e-9);
}

TEST(RoomTrajectory, HeldOutPosesAreNearTheTrajectoryButOffItsFrames) {
  const RoomTrajectory trajectory(1);
  for (int i = 0; i < 300; ++i) {
    const Eigen::Isometry3d held_out = trajectory.HeldOutPose(i);
    EXPECT_TRUE(ValidateRigid(held_out, 1e-9).ok());
    const Eigen::Isometry3d mid = trajectory.PoseAt((i + 0.5) / RoomSequence::kRateHz);
    EXPECT_LE((held_out.translation() - mid.translation()).norm(),
              RoomTrajectory::kHeldOutMaxOffsetM + 1e-12);
    EXPECT_LE(AngleBetween(held_out, mid), RoomTrajectory::kHeldOutMaxAngleRad + 1e-12);
    // Not any frame's pose: both neighbours are at least a few millimetres or a few mrad away.
    for (int frame : {i, i + 1}) {
      const Eigen::Isometry3d T = trajectory.PoseAt(RoomSequence::FrameTimeS(frame));
      EXPECT_GT((held_out.translation() - T.translation()).norm() + AngleBetween(held_out, T),
                5e-3);
    }
  }
  EXPECT_TRUE(trajectory.HeldOutPose(17).matrix() == RoomTrajectory(1).HeldOutPose(17).matrix());
}

TEST(RoomTrajectory, LooksAtTheObjects) {
  // Over one loop at 15 Hz (low resolution, same field of view): objects fill a good part of the
  // view on average and every object is seen well in some frame.
  const PinholeCamera camera = RoomCamera(160, 120, 525.0 / 4);
  // Small workloads: the first two seeds.
  const uint32_t seeds = testing::Workload(8u, 2u);
  for (uint32_t seed = 1; seed <= seeds; ++seed) {
    const RoomTrajectory trajectory(seed);
    const RoomScene room(seed);
    double object_fraction = 0;
    int frames = 0;
    std::set<int> seen;
    for (double t = 0; t < trajectory.LoopPeriodS(); t += 1.0 / RoomSequence::kRateHz, ++frames) {
      const cv::Mat ids = room.Render(camera, trajectory.PoseAt(t)).surface_id;
      std::map<int, int> pixels;
      for (auto it = ids.begin<uchar>(); it != ids.end<uchar>(); ++it) ++pixels[*it];
      for (const auto& [id, count] : pixels) {
        if (id < kFirstObjectSurface) continue;
        object_fraction += static_cast<double>(count) / ids.total();
        if (count >= 50) seen.insert(id);
      }
    }
    EXPECT_GE(object_fraction / frames, 0.05) << "seed " << seed;
    EXPECT_EQ(seen.size(), room.layout().boxes.size() + room.layout().spheres.size())
        << "seed " << seed;
  }
}

}  // namespace
}  // namespace paintbrush::client
