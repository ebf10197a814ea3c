// PinholeCamera::Resized: the same rays through the image at another size.
#include "common/geometry.h"

#include <gtest/gtest.h>

namespace paintbrush {
namespace {

// The ray (direction at depth 1) through a point of the image, in the camera frame.
Eigen::Vector3d RayAt(const PinholeCamera& c, double u, double v) { return c.Unproject(u, v, 1); }

TEST(PinholeCameraTest, ResizedKeepsTheRaysOfTheImageCorners) {
  const PinholeCamera camera{1920, 1080, 1000.0, 1010.0, 955.5, 541.25};
  const PinholeCamera half = camera.Resized(960, 540);
  EXPECT_EQ(half.width, 960);
  EXPECT_EQ(half.height, 540);
  EXPECT_DOUBLE_EQ(half.fx, 500.0);
  EXPECT_DOUBLE_EQ(half.fy, 505.0);
  // The image's outer corners (pixel edges, -0.5 and size - 0.5) see the same rays.
  EXPECT_TRUE(RayAt(half, -0.5, -0.5).isApprox(RayAt(camera, -0.5, -0.5)));
  EXPECT_TRUE(RayAt(half, 959.5, 539.5).isApprox(RayAt(camera, 1919.5, 1079.5)));
}

}  // namespace
}  // namespace paintbrush
