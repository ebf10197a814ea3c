// The ray march is bounded by a count of samples, not by its float step advancing: a camera whose
// rays are absurd (a focal length near zero makes every step vanish below float precision) still
// finishes, and a sane camera's rays never meet the bound.
#include <gtest/gtest.h>

#include "server/map/tsdf_map.h"
#include "tests/server/map/fused_plane.h"
#include "tests/watchdog.h"

namespace paintbrush::map {
namespace {

using paintbrush::testing::WithWatchdog;

// Samples a marched ray may take at most: four per voxel of the longest ray a sane camera casts
// within max_range_m (here 20 m at 4 cm), and a few more.
constexpr double kStepsPerRayBound = 4.0 * 20.0 / 0.04 * 6.0 + 16.0;

TEST(RaycastBoundTest, ZeroFocalLengthRaysEndWithinTheirSampleBound) {
  testing::FusedPlane plane;
  for (const bool predict : {true, false}) {
    PinholeCamera camera = testing::Camera320();
    camera.fx = camera.fy = 1e-6;
    const RaycastOptions options{20.0, 1.0, predict};
    const RenderedView view = WithWatchdog(60.0, "Raycast with fx = 1e-6", [&] {
      return plane.map.Raycast(camera, testing::PoseAt(Eigen::Vector3d::Zero(), 0.0), options);
    });
    EXPECT_EQ(view.depth_m.cols, camera.width);
    EXPECT_LE(static_cast<double>(view.work.march_steps),
              kStepsPerRayBound * static_cast<double>(view.work.rays_marched))
        << "predict " << predict;
  }
}

TEST(RaycastBoundTest, SaneRaysAreUnchangedByTheBound) {
  testing::FusedPlane plane;
  const RaycastOptions options{20.0, 1.0, false};
  const Eigen::Isometry3d T_W_C = testing::PoseAt(Eigen::Vector3d(0.02, 0.0, 0.0), 0.01);
  const RenderedView view = plane.map.Raycast(testing::Camera320(), T_W_C, options);
  EXPECT_GT(view.hit_fraction, 0.95);
  // Every hit lies on the plane n·p = offset, within a few millimetres, away from the edges of
  // the fused patch.
  const PinholeCamera cam = testing::Camera320();
  int checked = 0;
  for (int v = 8; v < cam.height - 8; v += 7) {
    for (int u = 8; u < cam.width - 8; u += 7) {
      const float d = view.depth_m.at<float>(v, u);
      if (d <= 0.0f) continue;
      const Eigen::Vector3d p_W = T_W_C * cam.Unproject(u, v, d);
      EXPECT_NEAR(plane.n.dot(p_W), plane.offset, 0.005) << u << "," << v;
      ++checked;
    }
  }
  EXPECT_GT(checked, 1000);
}

}  // namespace
}  // namespace paintbrush::map
