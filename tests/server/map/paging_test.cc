// Paging of the map's blocks to disk: a map paged out and back renders and labels exactly as one
// that never was; missing or corrupt page files are reported by name and their blocks refused;
// the resident-memory cap holds while fusing. The scene is exact: a wall and a floor (planes)
// seen along a corridor walked there and back.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "server/map/tsdf_map.h"

namespace paintbrush::map {
namespace {

constexpr double kMiB = 1024.0 * 1024.0;
constexpr double kWallX = 2.5;   // the wall: x = kWallX
constexpr double kFloorY = 1.2;  // the floor: y = kFloorY (camera y points down)

PinholeCamera Camera() { return {320, 240, 262.5, 262.5, 159.5, 119.5}; }

// The camera at (0, 0, z) looking along +x, the wall ahead, the floor below.
Eigen::Isometry3d PoseAt(double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI / 2 - 0.5, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0, 0, z);
  return T;
}

// Exact depth of the nearer of wall and floor, and a colour that varies over both.
RgbdFrame FrameAt(double z) {
  const PinholeCamera cam = Camera();
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = PoseAt(z);
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  frame.colour_bgr = cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(0, 0, 0));
  const Eigen::Vector3d o = frame.T_W_C.translation();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d dir = frame.T_W_C.linear() * cam.Unproject(u, v, 1.0);
      double best = 0;
      for (const auto& [axis, offset] : {std::pair{0, kWallX}, std::pair{1, kFloorY}}) {
        if (std::abs(dir[axis]) < 1e-9) continue;
        const double t = (offset - o[axis]) / dir[axis];
        if (t > 0 && (best == 0 || t < best)) best = t;
      }
      if (best == 0 || best > 12.0) continue;
      frame.depth_m.at<float>(v, u) = static_cast<float>(best);
      const Eigen::Vector3d p = o + best * dir;
      frame.colour_bgr.at<cv::Vec3b>(v, u) =
          cv::Vec3b(static_cast<uint8_t>(std::fmod(std::abs(p.z()) * 40.0, 255.0)),
                    static_cast<uint8_t>(std::fmod(std::abs(p.y()) * 90.0, 255.0)), 120);
    }
  }
  return frame;
}

// Positions of the walk: 0 to length_m along z and back.
std::vector<double> WalkThereAndBack(double length_m = 14.0) {
  std::vector<double> z;
  for (double s = 0; s <= length_m; s += 0.5) z.push_back(s);
  for (double s = length_m - 0.5; s >= 0.0; s -= 0.5) z.push_back(s);
  return z;
}

std::string FreshDir(const char* name) {
  const std::string dir =
      ::testing::TempDir() + "/paging_" + name + "_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  return dir;
}

TsdfMapOptions Options(double max_resident_mib, const std::string& page_dir) {
  TsdfMapOptions options;
  options.max_resident_mib = max_resident_mib;
  options.page_dir = page_dir;
  options.num_threads = 2;
  return options;
}

// Labels every surface voxel of `from` with a class that varies over the map.
std::vector<std::pair<VoxelKey, VoxelLabel>> LabelsFor(const TsdfMap& from) {
  std::vector<std::pair<VoxelKey, VoxelLabel>> labels;
  for (const SurfaceVoxel& voxel : from.SurfaceVoxels(1u << 30)) {
    const auto id = static_cast<ClassId>(1 + std::abs(voxel.key.x + 3 * voxel.key.z) % 4);
    labels.push_back({voxel.key, {id, Provenance::kPredicted}});
  }
  return labels;
}

// The world points of a view's depth (pixels with depth only).
std::vector<Eigen::Vector3f> HitPoints(const RenderedView& view, const Eigen::Isometry3d& T_W_C) {
  const PinholeCamera cam = Camera();
  std::vector<Eigen::Vector3f> points;
  for (int v = 0; v < view.depth_m.rows; ++v) {
    for (int u = 0; u < view.depth_m.cols; ++u) {
      const float d = view.depth_m.at<float>(v, u);
      if (d > 0) points.push_back((T_W_C * cam.Unproject(u, v, d)).cast<float>());
    }
  }
  return points;
}

TEST(PagingTest, PagedOutAndBackRendersAndLabelsExactlyAsNeverPaged) {
  const std::string dir = FreshDir("exact");
  TsdfMap never(Options(2048, FreshDir("never")));
  TsdfMap paged(Options(0, dir));  // cap 0: every block beyond the keep radius leaves memory
  for (double z : WalkThereAndBack()) {
    const RgbdFrame frame = FrameAt(z);
    never.Fuse(frame);
    paged.Fuse(frame);  // brings back the blocks the frame reaches
    const Eigen::Vector3d keep[] = {frame.T_W_C.translation()};
    ASSERT_TRUE(paged.EnforceResidentCap(keep, 1.0).ok());
  }
  // The walk back fused into blocks that had left memory on the way there.
  EXPECT_GT(paged.Paging().page_outs, 0u);
  EXPECT_GT(paged.Paging().page_ins, 0u);

  ASSERT_TRUE(paged.PageInNear(Eigen::Vector3d::Zero(), 1e3).ok());
  const auto labels = LabelsFor(never);
  ASSERT_GT(labels.size(), 1000u);
  EXPECT_EQ(never.WriteLabels(labels), labels.size());
  EXPECT_EQ(paged.WriteLabels(labels), labels.size());

  // Everything leaves memory: nothing is rendered until it comes back.
  ASSERT_TRUE(paged.EnforceResidentCap({}, 0.0).ok());
  const PagingStats out = paged.Paging();
  EXPECT_EQ(out.resident_leaves, 0u);
  EXPECT_EQ(out.paged_leaves, never.Stats().leaf_nodes);
  EXPECT_GT(out.paged_blocks, 1u);
  const Eigen::Isometry3d start = PoseAt(0.0);
  EXPECT_EQ(paged.Raycast(Camera(), start, RaycastOptions{}).hit_fraction, 0.0);
  EXPECT_EQ(paged.CountLabels().labelled(), labels.size());  // counted while on disk

  for (double z : {0.0, 6.0, 13.0}) {
    const Eigen::Isometry3d T_W_C = PoseAt(z);
    ASSERT_TRUE(paged.PageInNear(T_W_C.translation(), 20.0).ok());
    const RenderedView a = never.Raycast(Camera(), T_W_C, RaycastOptions{});
    const RenderedView b = paged.Raycast(Camera(), T_W_C, RaycastOptions{});
    ASSERT_GT(a.hit_fraction, 0.5);
    EXPECT_EQ(cv::norm(a.depth_m, b.depth_m, cv::NORM_INF), 0.0) << "z = " << z;
    EXPECT_EQ(cv::norm(a.shaded_bgr, b.shaded_bgr, cv::NORM_INF), 0.0) << "z = " << z;
    const std::vector<Eigen::Vector3f> points = HitPoints(a, T_W_C);
    EXPECT_EQ(never.LabelsAtPoints(points), paged.LabelsAtPoints(points)) << "z = " << z;
  }
  const PagingStats back = paged.Paging();
  EXPECT_EQ(back.paged_leaves, 0u);
  EXPECT_EQ(back.resident_leaves, never.Stats().leaf_nodes);
  EXPECT_EQ(paged.Stats().active_voxels, never.Stats().active_voxels);
  EXPECT_EQ(paged.CountLabels().labelled(), never.CountLabels().labelled());
  EXPECT_TRUE(std::filesystem::is_empty(dir));  // page files go once read back
}

// The centre (metres) of the block a page file holds, from its name block_X_Y_Z.vdb (voxels).
Eigen::Vector3d BlockCentre(const std::filesystem::path& file, double voxel) {
  int x = 0, y = 0, z = 0;
  EXPECT_EQ(std::sscanf(file.filename().c_str(), "block_%d_%d_%d.vdb", &x, &y, &z), 3);
  return (Eigen::Vector3d(x, y, z) + Eigen::Vector3d::Constant(63.5)) * voxel;
}

TEST(PagingTest, MissingOrCorruptPageFileIsReportedAndItsBlockRefused) {
  const std::string dir = FreshDir("corrupt");
  TsdfMap map(Options(0, dir));
  for (double z = 0; z <= 14.0; z += 0.5) map.Fuse(FrameAt(z));
  const uint64_t leaves = map.Stats().leaf_nodes;
  ASSERT_TRUE(map.EnforceResidentCap({}, 0.0).ok());
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 3u);

  // One file gone, one overwritten in its middle, one cut short.
  std::filesystem::remove(files[0]);
  {
    std::fstream f(files[1], std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(std::filesystem::file_size(files[1]) / 2));
    const std::string garbage(64, '\x5a');
    f.write(garbage.data(), static_cast<std::streamsize>(garbage.size()));
  }
  std::filesystem::resize_file(files[2], std::filesystem::file_size(files[2]) / 3);

  const double voxel = map.options().voxel_size_m;
  const Status missing = map.PageInNear(BlockCentre(files[0], voxel), 0.01);
  EXPECT_EQ(missing.code(), StatusCode::kNotFound);
  EXPECT_NE(missing.message().find(files[0].string()), std::string::npos) << missing.message();
  for (int i : {1, 2}) {
    const Status corrupt = map.PageInNear(BlockCentre(files[i], voxel), 0.01);
    EXPECT_EQ(corrupt.code(), StatusCode::kUnparsablePayload) << files[i];
    EXPECT_NE(corrupt.message().find(files[i].string()), std::string::npos) << corrupt.message();
  }
  // The rest comes back; the three blocks are refused, also by fusion and labelling.
  EXPECT_TRUE(map.PageInNear(Eigen::Vector3d::Zero(), 1e3).ok());
  EXPECT_EQ(map.Paging().refused_blocks, 3u);
  EXPECT_EQ(map.Paging().paged_blocks, 0u);
  EXPECT_LT(map.Stats().leaf_nodes, leaves);
  for (double z = 0; z <= 14.0; z += 2.0) map.Fuse(FrameAt(z));
  for (int i : {0, 1, 2}) {
    const Eigen::Vector3d centre = BlockCentre(files[i], voxel);
    for (const SurfaceVoxel& v : map.SurfaceVoxels(1u << 30)) {
      const Eigen::Vector3d offset = v.centre_W.cast<double>() - centre;
      ASSERT_GT(offset.cwiseAbs().maxCoeff(), 64 * voxel) << "a surface voxel in a refused block";
    }
    const Eigen::Vector3d p = centre;
    const VoxelKey key{static_cast<int32_t>(std::lround(p.x() / voxel)),
                       static_cast<int32_t>(std::lround(p.y() / voxel)),
                       static_cast<int32_t>(std::lround(p.z() / voxel))};
    const std::pair<VoxelKey, VoxelLabel> label{key, {1, Provenance::kUser}};
    EXPECT_EQ(map.WriteLabels(std::span(&label, 1)), 0u);
  }
  // The refused regions are not rendered as anything else: the others still are.
  EXPECT_GT(map.Raycast(Camera(), PoseAt(7.0), RaycastOptions{}).hit_fraction, 0.0);
}

TEST(PagingTest, ResidentCapHoldsWhileFusing) {
  constexpr double kCapMiB = 12.0;
  TsdfMap map(Options(kCapMiB, FreshDir("cap")));
  uint64_t peak = 0;
  for (double z : WalkThereAndBack(30.0)) {
    const RgbdFrame frame = FrameAt(z);
    map.Fuse(frame);
    const Eigen::Vector3d keep[] = {frame.T_W_C.translation()};
    ASSERT_TRUE(map.EnforceResidentCap(keep, 0.5).ok());
    peak = std::max(peak, map.Paging().resident_bytes);
    EXPECT_LE(static_cast<double>(map.Paging().resident_bytes), kCapMiB * kMiB) << "z = " << z;
  }
  // The cap was reached and held by paging, not by a small map.
  EXPECT_GT(map.Paging().page_outs, 0u);
  EXPECT_GT(map.Paging().paged_leaves + map.Paging().resident_leaves, 0u);
  EXPECT_GT(static_cast<double>(peak), 0.5 * kCapMiB * kMiB);
  TsdfMapOptions negative;
  negative.max_resident_mib = -1;
  EXPECT_EQ(negative.Validate().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::map
