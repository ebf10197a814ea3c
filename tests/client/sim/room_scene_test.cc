// Exactness of the analytic room: depth against closed-form values, distances, determinism.
#include "client/sim/room_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>

#include "client/sim/room_sequence.h"

namespace paintbrush::client {
namespace {

using sim::RoomCamera;

// A camera with the principal point on a pixel centre, so the centre pixel looks along the axis.
PinholeCamera CentredCamera(int width = 640, int height = 480, double f = 525.0) {
  PinholeCamera c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = f;
  c.cx = width / 2;
  c.cy = height / 2;
  return c;
}

// Camera at `eye` looking at `target`, world z up, rolled by `roll` about the optical axis.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         double roll = 0.0) {
  const Eigen::Vector3d forward = (target - eye).normalized();
  Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ());
  if (right.norm() < 1e-9) right = Eigen::Vector3d::UnitX();  // looking straight up or down
  right.normalize();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() << right, down, forward;
  T_W_C.linear() =
      T_W_C.linear() * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_W_C.translation() = eye;
  return T_W_C;
}

bool BytesEqual(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && a.isContinuous() && b.isContinuous() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

TEST(RoomScene, FrontalWallDepthIsExactAcrossTheImage) {
  const RoomScene room{RoomLayout{}};
  const PinholeCamera camera = RoomCamera();
  struct Case {
    Eigen::Vector3d eye, target;
    double roll, distance;
    int wall;
  };
  const Case cases[] = {
      {{2.0, 0.0, 1.5}, {4.0, 0.0, 1.5}, 0.0, 2.0, kWallPlusX},
      {{2.5, 0.3, 1.4}, {4.0, 0.3, 1.4}, 0.5, 1.5, kWallPlusX},  // rolled: still frontal
      {{0.2, -1.5, 1.5}, {0.2, -3.0, 1.5}, 0.0, 1.5, kWallMinusY},
      {{-2.25, 0.5, 1.6}, {-4.0, 0.5, 1.6}, -0.3, 1.75, kWallMinusX},
  };
  for (const Case& c : cases) {
    const RoomRender render = room.Render(camera, LookAt(c.eye, c.target, c.roll));
    double max_error = 0;
    int wrong_surface = 0;
    for (int v = 0; v < camera.height; ++v) {
      for (int u = 0; u < camera.width; ++u) {
        max_error = std::max(max_error, std::abs(render.depth_m.at<float>(v, u) - c.distance));
        wrong_surface += render.surface_id.at<uchar>(v, u) != c.wall;
      }
    }
    // Depth along the optical axis is the same everywhere; ray length would grow to ~1.2×.
    EXPECT_LE(max_error, 1e-4) << "wall at " << c.distance << " m";
    EXPECT_EQ(wrong_surface, 0);
  }
}

TEST(RoomScene, TiltedFloorDepthMatchesThePlane) {
  const RoomScene room{RoomLayout{}};
  const PinholeCamera camera = RoomCamera();
  const Eigen::Isometry3d T_W_C = LookAt({-1.0, 0.5, 1.5}, {1.0, -0.2, 0.2}, 0.2);
  const cv::Mat depth = room.RenderDepth(camera, T_W_C);
  int checked = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      // Depth z where the ray through (u, v) meets z_W = 0: o_z + z · (R d_C)_z = 0.
      const Eigen::Vector3d d_W = T_W_C.linear() * camera.Unproject(u, v, 1.0);
      if (d_W.z() >= 0) continue;
      const double z = -T_W_C.translation().z() / d_W.z();
      const Eigen::Vector3d hit = T_W_C.translation() + z * d_W;
      if (std::abs(hit.x()) > RoomScene::kHalfX - 0.01 ||
          std::abs(hit.y()) > RoomScene::kHalfY - 0.01) {
        continue;  // a wall comes first
      }
      max_error = std::max(max_error, std::abs(depth.at<float>(v, u) - z));
      ++checked;
    }
  }
  EXPECT_GT(checked, camera.width * camera.height / 2);
  EXPECT_LE(max_error, 1e-4);
}

TEST(RoomScene, SphereDepthProfileMatchesTheAnalyticValue) {
  RoomLayout layout;
  RoomSphere sphere;
  sphere.centre_W = {0.0, 0.0, 1.5};
  sphere.radius = 0.5;
  layout.spheres.push_back(sphere);
  const RoomScene room(layout);
  const PinholeCamera camera = CentredCamera();
  const double D = 2.5;  // camera to centre
  const RoomRender render = room.Render(camera, LookAt({-D, 0.0, 1.5}, sphere.centre_W));

  // In the camera frame the centre is (0, 0, D); the ray t·d, d = (x, y, 1), meets the sphere at
  // t = (D − √(D² − |d|²(D² − r²))) / |d|², and t is the depth.
  const double r = sphere.radius;
  int inside = 0, outside = 0;
  double max_error = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d d = camera.Unproject(u, v, 1.0);
      const double disc = D * D - d.squaredNorm() * (D * D - r * r);
      const float depth = render.depth_m.at<float>(v, u);
      if (disc > 1e-6) {
        const double t = (D - std::sqrt(disc)) / d.squaredNorm();
        max_error = std::max(max_error, std::abs(depth - t));
        EXPECT_EQ(render.surface_id.at<uchar>(v, u), room.SphereSurfaceId(0));
        ++inside;
      } else if (disc < -1e-6) {
        EXPECT_GT(depth, D) << "pixel " << u << "," << v << " misses the sphere";
        ++outside;
      }
    }
  }
  // The silhouette's radius is f·r/√(D² − r²) ≈ 107 px: about 36 000 pixels.
  const double silhouette_px = camera.fx * r / std::sqrt(D * D - r * r);
  EXPECT_NEAR(inside, std::numbers::pi * silhouette_px * silhouette_px, 0.02 * inside);
  EXPECT_GT(outside, 200000);
  EXPECT_LE(max_error, 1e-4);
  EXPECT_NEAR(render.depth_m.at<float>(240, 320), D - r, 1e-6);
}

TEST(RoomScene, BoxDepthIsExactForAxisAlignedAndTurnedBoxes) {
  RoomLayout layout;
  RoomBox aligned;
  aligned.centre_W = {1.0, 0.0, 0.5};
  aligned.half_extents = {0.5, 0.5, 0.5};
  layout.boxes.push_back(aligned);
  RoomBox turned;
  turned.centre_W = {1.0, 2.0, 0.5};
  turned.half_extents = {0.3, 0.3, 0.5};
  turned.R_W_B =
      Eigen::AngleAxisd(std::numbers::pi / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  layout.boxes.push_back(turned);
  const RoomScene room(layout);
  const PinholeCamera camera = CentredCamera();

  // Facing the aligned box's front face (x = 0.5) from x = −1: depth 1.5 wherever it is seen.
  const RoomRender front = room.Render(camera, LookAt({-1.0, 0.0, 0.5}, {1.0, 0.0, 0.5}));
  for (int v = 240 - 170; v <= 240 + 170; ++v) {
    for (int u = 320 - 170; u <= 320 + 170; ++u) {
      ASSERT_NEAR(front.depth_m.at<float>(v, u), 1.5, 1e-4) << u << "," << v;
      ASSERT_EQ(front.surface_id.at<uchar>(v, u), room.BoxSurfaceId(0));
    }
  }
  // Facing the turned box's vertical edge (at x = 1 − 0.3√2) from x = −1.
  const RoomRender edge = room.Render(camera, LookAt({-1.0, 2.0, 0.5}, {1.0, 2.0, 0.5}));
  EXPECT_NEAR(edge.depth_m.at<float>(240, 320), 2.0 - 0.3 * std::sqrt(2.0), 1e-4);
  EXPECT_EQ(edge.surface_id.at<uchar>(240, 320), room.BoxSurfaceId(1));
  // Every pixel on the turned box back-projects onto its faces.
  int on_box = 0;
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      if (edge.surface_id.at<uchar>(v, u) != room.BoxSurfaceId(1)) continue;
      const Eigen::Vector3d p_W = LookAt({-1.0, 2.0, 0.5}, {1.0, 2.0, 0.5}) *
                                  camera.Unproject(u, v, edge.depth_m.at<float>(v, u));
      const Eigen::Vector3d p_B = turned.R_W_B.transpose() * (p_W - turned.centre_W);
      const Eigen::Vector3d q = p_B.cwiseAbs() - turned.half_extents;
      ASSERT_NEAR(q.maxCoeff(), 0.0, 1e-5) << u << "," << v;
      ++on_box;
    }
  }
  EXPECT_GT(on_box, 10000);
}

TEST(RoomScene, LookingUpFromTheTrajectorySeesOnlyTheCeiling) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const RoomScene room(seed);
    const RoomTrajectory trajectory(seed);
    for (double t : {0.0, 3.3, 9.1}) {
      const Eigen::Vector3d eye = trajectory.PositionAt(t);
      const cv::Mat depth =
          room.RenderDepth(RoomCamera(), LookAt(eye, eye + Eigen::Vector3d::UnitZ()));
      double lo, hi;
      cv::minMaxLoc(depth, &lo, &hi);
      EXPECT_NEAR(lo, RoomScene::kHeight - eye.z(), 1e-4);
      EXPECT_NEAR(hi, RoomScene::kHeight - eye.z(), 1e-4);
    }
  }
}

TEST(RoomScene, DistanceToSurfaceIsExactAtKnownPoints) {
  RoomLayout layout;
  RoomBox box;
  box.centre_W = {1.0, 0.0, 0.5};
  box.half_extents = {0.5, 0.5, 0.5};
  layout.boxes.push_back(box);
  RoomSphere sphere;
  sphere.centre_W = {-1.0, 0.0, 1.5};
  sphere.radius = 0.5;
  layout.spheres.push_back(sphere);
  const RoomScene room(layout);

  EXPECT_NEAR(room.DistanceToSurface({0.0, 2.0, 1.5}), 1.0, 1e-12);    // wall +y
  EXPECT_NEAR(room.DistanceToSurface({3.5, -2.9, 2.0}), 0.1, 1e-12);   // wall −y
  EXPECT_NEAR(room.DistanceToSurface({1.0, 0.0, 1.25}), 0.25, 1e-12);  // above the box top
  EXPECT_NEAR(room.DistanceToSurface({1.8, 0.9, 1.0}), 0.5, 1e-12);    // off the box's top edge
  EXPECT_NEAR(room.DistanceToSurface({1.0, 0.0, 0.6}), 0.4, 1e-12);    // inside the box
  EXPECT_NEAR(room.DistanceToSurface({-1.0, 0.0, 2.3}), 0.3, 1e-12);   // above the sphere
  EXPECT_NEAR(room.SignedDistance({-1.0, 0.0, 2.3}), 0.3, 1e-12);
  EXPECT_NEAR(room.SignedDistance({-1.0, 0.0, 1.5}), -0.5, 1e-12);  // sphere centre
  EXPECT_NEAR(room.SignedDistance({1.0, 0.0, 0.6}), -0.4, 1e-12);
  EXPECT_NEAR(room.SignedDistance({5.0, 0.0, 1.0}), -1.0, 1e-12);  // outside the room
}

TEST(RoomScene, SameSeedGivesIdenticalBytesAndOtherSeedsDiffer) {
  const PinholeCamera camera = RoomCamera();
  const Eigen::Isometry3d T_W_C = RoomTrajectory(5).PoseAt(2.0);
  const RoomRender a = RoomScene(5).Render(camera, T_W_C);
  const RoomRender b = RoomScene(5).Render(camera, T_W_C);
  EXPECT_TRUE(BytesEqual(a.depth_m, b.depth_m));
  EXPECT_TRUE(BytesEqual(a.colour_bgr, b.colour_bgr));
  EXPECT_TRUE(BytesEqual(a.surface_id, b.surface_id));

  for (uint32_t other : {6u, 7u, 1000u}) {
    const RoomRender c = RoomScene(other).Render(camera, T_W_C);
    cv::Mat differs;
    cv::compare(a.depth_m, c.depth_m, differs, cv::CMP_NE);
    EXPECT_GT(cv::countNonZero(differs), static_cast<int>(a.depth_m.total() / 20))
        << "seed " << other;
    EXPECT_FALSE(BytesEqual(a.colour_bgr, c.colour_bgr));
  }
}

TEST(RoomScene, RenderSizesAndTypes) {
  const RoomScene room(1);
  const Eigen::Isometry3d T_W_C = RoomTrajectory(1).PoseAt(0.0);
  for (const auto& [w, h] : {std::pair{640, 480}, std::pair{321, 243}, std::pair{1, 1}}) {
    const PinholeCamera camera = RoomCamera(w, h, 525.0 * w / 640);
    const RoomRender render = room.Render(camera, T_W_C);
    EXPECT_EQ(render.depth_m.type(), CV_32FC1);
    EXPECT_EQ(render.colour_bgr.type(), CV_8UC3);
    EXPECT_EQ(render.surface_id.type(), CV_8UC1);
    for (const cv::Mat* m : {&render.depth_m, &render.colour_bgr, &render.surface_id}) {
      EXPECT_EQ(m->cols, w);
      EXPECT_EQ(m->rows, h);
    }
    const cv::Mat depth_only = room.RenderDepth(camera, T_W_C);
    EXPECT_TRUE(BytesEqual(depth_only, render.depth_m));
    EXPECT_TRUE(BytesEqual(room.RenderColour(camera, T_W_C), render.colour_bgr));
  }
}

TEST(RoomScene, RandomLayoutsHaveTurnedAndAlignedBoxesAndSpheres) {
  for (uint32_t seed = 1; seed <= 30; ++seed) {
    const RoomScene room(seed);
    const RoomLayout& layout = room.layout();
    ASSERT_GE(layout.boxes.size(), 4u) << "seed " << seed;
    ASSERT_GE(layout.spheres.size(), 3u) << "seed " << seed;
    int aligned = 0, turned = 0;
    for (const RoomBox& box : layout.boxes) {
      (box.R_W_B.isIdentity(1e-12) ? aligned : turned)++;
      EXPECT_NEAR(box.centre_W.z(), box.half_extents.z(), 1e-12);  // standing on the floor
      EXPECT_LE(box.centre_W.z() + box.half_extents.z(), RoomScene::kMaxObjectTopM);
    }
    EXPECT_GE(aligned, 1);
    EXPECT_GE(turned, 1);
    for (const RoomSphere& s : layout.spheres) {
      EXPECT_LE(s.centre_W.z() + s.radius, RoomScene::kMaxObjectTopM);
      // Resting on something: the point below the sphere is on a surface.
      EXPECT_NEAR(room.DistanceToSurface(s.centre_W - Eigen::Vector3d(0, 0, s.radius)), 0.0, 1e-9);
      EXPECT_LE(std::abs(s.centre_W.x()) + s.radius, RoomScene::kHalfX);
      EXPECT_LE(std::abs(s.centre_W.y()) + s.radius, RoomScene::kHalfY);
    }
    // No object inside another: each object's centre is inside itself only.
    int inside_others = 0;
    for (const RoomBox& box : layout.boxes)
      inside_others += room.SignedDistance(box.centre_W) > -box.half_extents.minCoeff() + 1e-9;
    for (const RoomSphere& s : layout.spheres)
      inside_others += std::abs(room.SignedDistance(s.centre_W) + s.radius) > 1e-9;
    EXPECT_EQ(inside_others, 0) << "seed " << seed;
  }
}

TEST(RoomScene, SurfacesAreTexturedAndDistinctInColour) {
  const RoomScene room(1);
  const RoomRender render = room.Render(RoomCamera(), RoomTrajectory(1).PoseAt(0.0));
  // Per surface seen by at least 2000 pixels: mean colour, and texture (spread) within it.
  std::vector<cv::Scalar> means;
  for (int id = kFloor; id < room.SphereSurfaceId(static_cast<int>(room.layout().spheres.size()));
       ++id) {
    const cv::Mat mask = render.surface_id == id;
    if (cv::countNonZero(mask) < 2000) continue;
    cv::Scalar mean, spread;
    cv::meanStdDev(render.colour_bgr, mean, spread, mask);
    EXPECT_GT(spread[0] + spread[1] + spread[2], 15.0) << room.SurfaceName(id) << " looks flat";
    means.push_back(mean);
  }
  ASSERT_GE(means.size(), 4u);
  for (size_t i = 0; i < means.size(); ++i) {
    for (size_t j = i + 1; j < means.size(); ++j) {
      EXPECT_GT(cv::norm(means[i] - means[j]), 10.0) << "surfaces " << i << " and " << j;
    }
  }
}

}  // namespace
}  // namespace paintbrush::client
