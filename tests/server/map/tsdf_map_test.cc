// TsdfMap: fusion and raycasting against exact synthetic geometry.
#include "server/map/tsdf_map.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush::map {
namespace {

PinholeCamera Camera640() { return {640, 480, 525.0, 525.0, 319.5, 239.5}; }

// Depth image of the plane n·p_W = offset seen from T_W_C (0 where the plane is behind).
cv::Mat PlaneDepth(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
                   const Eigen::Vector3d& n_W, double offset) {
  cv::Mat depth(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  const Eigen::Vector3d o = T_W_C.translation();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d dir_W = T_W_C.linear() * cam.Unproject(u, v, 1.0);
      const double denom = n_W.dot(dir_W);
      if (std::abs(denom) < 1e-9) continue;
      const double t = (offset - n_W.dot(o)) / denom;  // depth along the optical axis
      if (t > 0) depth.at<float>(v, u) = static_cast<float>(t);
    }
  }
  return depth;
}

Eigen::Isometry3d LookAlongZ(const Eigen::Vector3d& position, double yaw_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = position;
  return T;
}

RgbdFrame MakeFrame(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C, cv::Mat depth) {
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = T_W_C;
  frame.depth_m = std::move(depth);
  frame.colour_bgr = cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(40, 120, 200));
  return frame;
}

// Finds the zero crossing of the fused TSDF along `dir` through `p` by bisection.
double ZeroCrossingAlong(const TsdfMap& map, const Eigen::Vector3d& p, const Eigen::Vector3d& dir) {
  double lo = -0.1, hi = 0.1;  // lo in front (positive), hi behind (negative)
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    const auto sdf = map.InterpolateSdf(p + mid * dir);
    if (!sdf) return std::nan("");
    (*sdf > 0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

TEST(TsdfMapTest, PlaneZeroCrossingWithinTwoMillimetres) {
  TsdfMap map(TsdfMapOptions{});
  const PinholeCamera cam = Camera640();
  // A slanted plane (not aligned with the voxel grid), seen from three poses.
  const Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.1, -1.0).normalized();
  const double offset = n.dot(Eigen::Vector3d(0.013, 0.007, 2.5));
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.05 * i, 0.0, 0.0), 0.03 * i);
    const FusionSummary summary =
        map.Fuse(MakeFrame(cam, T_W_C, PlaneDepth(cam, T_W_C, n, offset)));
    EXPECT_GT(summary.voxels_updated, 10000u);
  }
  int checked = 0;
  for (double x = -0.6; x <= 0.6; x += 0.1) {
    for (double y = -0.4; y <= 0.4; y += 0.1) {
      // A point on the plane near (x, y), then search along the normal (which points at the
      // camera).
      Eigen::Vector3d p(x, y, 0.0);
      p.z() = (offset - n.x() * x - n.y() * y) / n.z();
      const double crossing = ZeroCrossingAlong(map, p, -n);
      ASSERT_FALSE(std::isnan(crossing)) << "unobserved at " << p.transpose();
      EXPECT_LE(std::abs(crossing), 0.002) << "at " << p.transpose();
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(TsdfMapTest, RaycastOfPlaneMatchesItsDepth) {
  TsdfMap map(TsdfMapOptions{});
  const PinholeCamera cam = Camera640();
  const Eigen::Vector3d n = Eigen::Vector3d(0.0, 0.3, -1.0).normalized();
  const double offset = n.dot(Eigen::Vector3d(0, 0, 3.0));
  map.Fuse(MakeFrame(cam, Eigen::Isometry3d::Identity(),
                     PlaneDepth(cam, Eigen::Isometry3d::Identity(), n, offset)));
  const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.1, 0.05, 0.2), 0.05);
  const RenderedView view = map.Raycast(cam, T_W_C, RaycastOptions{});
  const cv::Mat truth = PlaneDepth(cam, T_W_C, n, offset);
  int hits = 0, close = 0, within_voxel = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const float d = view.depth_m.at<float>(v, u);
      if (d <= 0) continue;
      ++hits;
      const float error = std::abs(d - truth.at<float>(v, u));
      close += error < 0.005f;
      within_voxel += error < 0.04f;
    }
  }
  EXPECT_GT(hits, 0.8 * cam.width * cam.height);
  // Rays that graze the edge of the observed patch land less precisely.
  EXPECT_GE(close, 0.99 * hits);
  EXPECT_GE(within_voxel, 0.999 * hits);
  EXPECT_NEAR(view.hit_fraction, static_cast<double>(hits) / (cam.width * cam.height), 1e-9);
  // Colour was fused: the view shows the frame's colour, shaded.
  const cv::Vec3b centre = view.shaded_bgr.at<cv::Vec3b>(cam.height / 2, cam.width / 2);
  EXPECT_GT(centre[2], centre[0]);
  EXPECT_GT(centre[1], centre[0]);
}

// A frame larger than max_fusion_pixels fuses at that resolution: the same surface as at its own
// resolution (the zero crossing within a millimetre of it), from a plan over far fewer pixels.
TEST(TsdfMapTest, LargeFrameFusesAtTheFusionResolution) {
  const PinholeCamera cam{1920, 1080, 1500.0, 1500.0, 959.5, 539.5};
  const Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.1, -1.0).normalized();
  const double offset = n.dot(Eigen::Vector3d(0.013, 0.007, 2.5));
  TsdfMapOptions full_options;
  full_options.max_fusion_pixels = 0;
  TsdfMap reduced(TsdfMapOptions{}), full(full_options);
  ASSERT_EQ(TsdfMapOptions{}.max_fusion_pixels, 640 * 480);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.05 * i, 0.0, 0.0), 0.03 * i);
    const RgbdFrame frame = MakeFrame(cam, T_W_C, PlaneDepth(cam, T_W_C, n, offset));
    const FusionSummary a = reduced.Fuse(frame);
    const FusionSummary b = full.Fuse(frame);
    // The same leaves, within the band's pixel-sized edge.
    EXPECT_NEAR(static_cast<double>(a.leaves_touched), static_cast<double>(b.leaves_touched),
                0.05 * static_cast<double>(b.leaves_touched));
  }
  int checked = 0;
  for (double x = -0.6; x <= 0.6; x += 0.1) {
    for (double y = -0.3; y <= 0.3; y += 0.1) {
      Eigen::Vector3d p(x, y, 0.0);
      p.z() = (offset - n.x() * x - n.y() * y) / n.z();
      const double a = ZeroCrossingAlong(reduced, p, -n), b = ZeroCrossingAlong(full, p, -n);
      ASSERT_FALSE(std::isnan(a) || std::isnan(b)) << "unobserved at " << p.transpose();
      EXPECT_LE(std::abs(a), 0.002) << "at " << p.transpose();
      EXPECT_LE(std::abs(a - b), 0.001) << "at " << p.transpose();
      ++checked;
    }
  }
  EXPECT_GE(checked, 70);
  // Colour was fused from the averaged image.
  const RenderedView view = reduced.Raycast(Camera640(), Eigen::Isometry3d::Identity(), {});
  const cv::Vec3b centre = view.shaded_bgr.at<cv::Vec3b>(240, 320);
  EXPECT_GT(centre[2], centre[0]);
}

TEST(TsdfMapTest, EmptyMapRendersNothing) {
  TsdfMap map(TsdfMapOptions{});
  const RenderedView view = map.Raycast(Camera640(), Eigen::Isometry3d::Identity(), {});
  EXPECT_EQ(cv::countNonZero(view.depth_m), 0);
  EXPECT_EQ(view.hit_fraction, 0.0);
  EXPECT_EQ(map.Stats().active_voxels, 0u);
}

TEST(TsdfMapTest, DirtyLeavesAreTheFusedBand) {
  TsdfMap map(TsdfMapOptions{});
  const PinholeCamera cam = Camera640();
  const Eigen::Vector3d n(0, 0, -1);
  map.Fuse(MakeFrame(cam, Eigen::Isometry3d::Identity(),
                     PlaneDepth(cam, Eigen::Isometry3d::Identity(), n, -2.0)));
  const std::vector<Eigen::Vector3i> dirty = map.TakeDirtyLeaves();
  ASSERT_FALSE(dirty.empty());
  const double voxel = map.options().voxel_size_m;
  for (const Eigen::Vector3i& origin : dirty) {
    // Every dirty leaf's z-range overlaps the band 2 m ± truncation.
    const double z0 = (origin.z() - 0.5) * voxel, z1 = (origin.z() + 7.5) * voxel;
    EXPECT_LE(z0, 2.0 + map.options().truncation_m());
    EXPECT_GE(z1, 2.0 - map.options().truncation_m());
    EXPECT_EQ(origin.x() % 8, 0);
  }
  EXPECT_EQ(map.DirtyLeafCount(), 0u);
  EXPECT_TRUE(map.TakeDirtyLeaves().empty());
  // Leaves are allocated from a sampled band, so a few may hold no updated voxel.
  EXPECT_LE(dirty.size(), map.Stats().leaf_nodes);
  EXPECT_GE(dirty.size(), 0.9 * map.Stats().leaf_nodes);
}

TEST(TsdfMapTest, ParallelFusionEqualsSerialFusion) {
  TsdfMapOptions serial_options, parallel_options;
  serial_options.num_threads = 1;
  parallel_options.num_threads = 2;
  TsdfMap serial(serial_options), parallel(parallel_options);
  const PinholeCamera cam = Camera640();
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, 0.1, -1.0).normalized();
  for (int i = 0; i < 4; ++i) {
    const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.1 * i, 0, 0), -0.05 * i);
    const RgbdFrame frame = MakeFrame(cam, T_W_C, PlaneDepth(cam, T_W_C, n, -2.0));
    serial.Fuse(frame);
    parallel.Fuse(frame);
  }
  EXPECT_EQ(serial.Stats().active_voxels, parallel.Stats().active_voxels);
  const Eigen::Isometry3d T = LookAlongZ({0.05, 0, 0}, 0.02);
  const RenderedView a = serial.Raycast(cam, T, {}), b = parallel.Raycast(cam, T, {});
  EXPECT_EQ(cv::norm(a.depth_m, b.depth_m, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.shaded_bgr, b.shaded_bgr, cv::NORM_INF), 0.0);
}

// Fusion in slices (the smallest budget: one chunk of leaves per step) leaves the map exactly as
// one Fuse() call does: the same voxels, the same views, the same changed leaves.
TEST(TsdfMapTest, SlicedFusionEqualsWholeFusion) {
  TsdfMap whole(TsdfMapOptions{}), sliced(TsdfMapOptions{});
  const PinholeCamera cam = Camera640();
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, 0.1, -1.0).normalized();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.1 * i, 0, 0), -0.05 * i);
    const RgbdFrame frame = MakeFrame(cam, T_W_C, PlaneDepth(cam, T_W_C, n, -2.0));
    const FusionSummary a = whole.Fuse(frame);
    FusionJobPtr job = sliced.PlanFusion(frame);
    int allocate_steps = 1, integrate_steps = 1;
    while (!sliced.AllocateSlice(job.get(), 1e-9)) ++allocate_steps;
    while (!sliced.IntegrateSlice(job.get(), 1e-9)) ++integrate_steps;
    const FusionSummary b = sliced.FinishFusion(job.get());
    EXPECT_GT(integrate_steps, 1) << "the frame was not fused in slices";
    EXPECT_EQ(allocate_steps > 1, a.leaves_touched > TsdfMap::kAllocateChunk);
    EXPECT_EQ(a.leaves_touched, b.leaves_touched);
    EXPECT_EQ(a.leaves_allocated, b.leaves_allocated);
    EXPECT_EQ(a.voxels_updated, b.voxels_updated);
    std::vector<Eigen::Vector3i> dirty_a = whole.TakeDirtyLeaves(),
                                 dirty_b = sliced.TakeDirtyLeaves();
    const auto less = [](const Eigen::Vector3i& p, const Eigen::Vector3i& q) {
      return std::lexicographical_compare(p.data(), p.data() + 3, q.data(), q.data() + 3);
    };
    std::sort(dirty_a.begin(), dirty_a.end(), less);
    std::sort(dirty_b.begin(), dirty_b.end(), less);
    EXPECT_EQ(dirty_a, dirty_b);
  }
  EXPECT_EQ(whole.FramesFused(), 3u);
  EXPECT_EQ(sliced.FramesFused(), 3u);
  EXPECT_EQ(whole.Stats().active_voxels, sliced.Stats().active_voxels);
  const Eigen::Isometry3d T = LookAlongZ({0.05, 0, 0}, 0.02);
  const RenderedView a = whole.Raycast(cam, T, {}), b = sliced.Raycast(cam, T, {});
  EXPECT_GT(a.hit_fraction, 0.5);
  EXPECT_EQ(cv::norm(a.depth_m, b.depth_m, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(a.shaded_bgr, b.shaded_bgr, cv::NORM_INF), 0.0);
}

// A wall at z = 2.5 m and, in front of it, a square plate (half-size 0.2 m) at z = 1.5 m, both
// facing the camera's -z; depth along the optical axis, 0 where neither is met.
cv::Mat PlateAndWallDepth(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
                          bool with_wall) {
  cv::Mat depth(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  const Eigen::Vector3d o = T_W_C.translation();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d dir_W = T_W_C.linear() * cam.Unproject(u, v, 1.0);
      if (dir_W.z() <= 1e-9) continue;
      const double t_plate = (1.5 - o.z()) / dir_W.z();
      const Eigen::Vector3d q = o + t_plate * dir_W;
      if (t_plate > 0 && std::abs(q.x() - 0.1) <= 0.2 && std::abs(q.y() + 0.05) <= 0.2) {
        depth.at<float>(v, u) = static_cast<float>(t_plate);
      } else if (with_wall) {
        depth.at<float>(v, u) = static_cast<float>((2.5 - o.z()) / dir_W.z());
      }
    }
  }
  return depth;
}

// First positive-to-negative crossing of the trilinear TSDF along the ray of pixel (u, v), by
// steps of a tenth of a voxel from the camera and bisection; 0 when there is none.
double ReferenceMarch(const TsdfMap& map, const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
                      int u, int v, double max_depth) {
  const Eigen::Vector3d dir_W = T_W_C.linear() * cam.Unproject(u, v, 1.0);
  const double step = 0.1 * map.options().voxel_size_m / dir_W.norm();
  std::optional<float> prev;
  for (double t = 0.05; t < max_depth; t += step) {
    const std::optional<float> sdf = map.InterpolateSdf(T_W_C.translation() + t * dir_W);
    if (prev && sdf && *prev > 0 && *sdf < 0) {
      double lo = t - step, hi = t;
      for (int i = 0; i < 40; ++i) {
        const double mid = 0.5 * (lo + hi);
        const std::optional<float> f = map.InterpolateSdf(T_W_C.translation() + mid * dir_W);
        if (!f) break;
        (*f > 0 ? lo : hi) = mid;
      }
      return 0.5 * (lo + hi);
    }
    prev = sdf;
  }
  return 0;
}

std::unique_ptr<TsdfMap> FusePlateAndWall(bool with_wall) {
  auto map = std::make_unique<TsdfMap>(TsdfMapOptions{});
  const PinholeCamera cam = Camera640();
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d T_W_C =
        LookAlongZ(Eigen::Vector3d(0.06 * i - 0.06, 0.02 * i, 0), 0.04 * i - 0.04);
    map->Fuse(MakeFrame(cam, T_W_C, PlateAndWallDepth(cam, T_W_C, with_wall)));
  }
  return map;
}

// Within 12 pixels of a depth discontinuity (the plate's outline), where the plate and the wall
// share voxel neighbourhoods and the nearest-voxel fallback decides.
bool NearDepthEdge(const cv::Mat& truth, int u, int v) {
  const float z = truth.at<float>(v, u);
  for (int dv = -12; dv <= 12; dv += 4) {
    for (int du = -12; du <= 12; du += 4) {
      const int uu = std::clamp(u + du, 0, truth.cols - 1);
      const int vv = std::clamp(v + dv, 0, truth.rows - 1);
      if (std::abs(truth.at<float>(vv, uu) - z) > 0.5f) return true;
    }
  }
  return false;
}

TEST(TsdfMapTest, ThinPlateInFrontOfWallIsRendered) {
  const std::unique_ptr<TsdfMap> map_ptr = FusePlateAndWall(true);
  const TsdfMap& map = *map_ptr;
  const PinholeCamera cam = Camera640();
  const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.03, -0.01, 0.1), 0.02);
  const RenderedView view = map.Raycast(cam, T_W_C, RaycastOptions{});
  const cv::Mat truth = PlateAndWallDepth(cam, T_W_C, true);
  int plate = 0, plate_close = 0, wall = 0, wall_close = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const float z = truth.at<float>(v, u), d = view.depth_m.at<float>(v, u);
      if (NearDepthEdge(truth, u, v) || z <= 0) continue;
      if (z < 2.0f) {
        ++plate;
        plate_close += std::abs(d - z) < 0.01f;
      } else if (d > 0) {
        ++wall;
        wall_close += std::abs(d - z) < 0.01f;
      }
    }
  }
  ASSERT_GT(plate, 10000);
  EXPECT_GE(plate_close, 0.999 * plate);  // the plate is never marched through
  ASSERT_GT(wall, 50000);
  EXPECT_GE(wall_close, 0.99 * wall);
}

TEST(TsdfMapTest, RaycastEqualsReferenceMarch) {
  const std::unique_ptr<TsdfMap> map_ptr = FusePlateAndWall(true);
  const TsdfMap& map = *map_ptr;
  const PinholeCamera cam = Camera640();
  const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(-0.05, 0.03, 0.2), -0.03);
  const RenderedView view = map.Raycast(cam, T_W_C, RaycastOptions{});
  const cv::Mat truth = PlateAndWallDepth(cam, T_W_C, true);
  int reference_hits = 0, both = 0, within_mm = 0, behind = 0;
  for (int v = 3; v < cam.height; v += 9) {
    for (int u = 3; u < cam.width; u += 9) {
      if (NearDepthEdge(truth, u, v)) continue;
      const double ref = ReferenceMarch(map, cam, T_W_C, u, v, 4.0);
      if (ref <= 0) continue;
      ++reference_hits;
      const float d = view.depth_m.at<float>(v, u);
      if (d <= 0) continue;
      ++both;
      within_mm += std::abs(d - ref) <= 0.001;
      behind += d > ref + 0.01;  // a surface in front was missed
    }
  }
  ASSERT_GT(reference_hits, 2000);
  EXPECT_GE(both, 0.995 * reference_hits);
  EXPECT_GE(within_mm, 0.99 * both);
  EXPECT_LE(behind, 0.002 * both);
}

TEST(TsdfMapTest, RaysMarchOnlyWhereSurfaceBricksAre) {
  const std::unique_ptr<TsdfMap> map_ptr = FusePlateAndWall(false);  // the plate alone
  const TsdfMap& map = *map_ptr;
  const PinholeCamera cam = Camera640();
  const Eigen::Isometry3d T_W_C = LookAlongZ(Eigen::Vector3d(0.02, 0.0, 0.1), 0.01);
  const RenderedView view = map.Raycast(cam, T_W_C, RaycastOptions{});
  const int plate_pixels = cv::countNonZero(PlateAndWallDepth(cam, T_W_C, false));
  ASSERT_GT(plate_pixels, 20000);
  EXPECT_GE(view.hit_fraction * cam.width * cam.height, 0.97 * plate_pixels);
  // Rays that miss every brick box cost nothing; the boxes hug the plate to about a voxel.
  EXPECT_LE(view.work.rays_searched(), 1.3 * plate_pixels);
  EXPECT_GE(static_cast<double>(view.work.rays_searched()),
            view.hit_fraction * cam.width * cam.height);
  EXPECT_GT(view.work.trilinear_samples, 0u);
}

TEST(TsdfMapTest, OptionsOutOfRangeAreNamed) {
  TsdfMapOptions options;
  options.voxel_size_m = 0;
  EXPECT_NE(options.Validate().message().find("voxel_size_m"), std::string::npos);
  options = {};
  options.truncation_voxels = 0.5;
  EXPECT_NE(options.Validate().message().find("truncation_voxels"), std::string::npos);
  options = {};
  options.max_fusion_pixels = -1;
  EXPECT_NE(options.Validate().message().find("max_fusion_pixels"), std::string::npos);
  options = {};
  EXPECT_TRUE(options.Validate().ok());
}

}  // namespace
}  // namespace paintbrush::map
