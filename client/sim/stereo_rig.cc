#include "client/sim/stereo_rig.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "client/sim/procedural_texture.h"

namespace paintbrush::client::sim {
namespace {

// Roughly Gaussian noise of unit standard deviation: the sum of the four bytes of one hash
// (Irwin–Hall with four terms), so that the value of one pixel depends on nothing but its
// coordinates and the salt.
float PixelNoise(int u, int v, uint32_t salt) {
  const uint32_t h = LatticeBits(u, v, salt);
  const float sum =
      static_cast<float>((h & 0xFF) + ((h >> 8) & 0xFF) + ((h >> 16) & 0xFF) + (h >> 24));
  // Four uniform bytes: mean 4 · 127.5, variance 4 · (256² − 1) / 12.
  constexpr float kMean = 510.0f, kInvStd = 0.0067658f;  // 1 / sqrt(4 · 65535 / 12)
  return (sum - kMean) * kInvStd;
}

uint32_t FrameSalt(uint32_t seed, uint64_t index, int cam) {
  return static_cast<uint32_t>((seed * 0x9E3779B1u) ^ (index * 0x85EBCA77u) ^ (cam * 0x27D4EB2Fu)) |
         1u;
}

}  // namespace

Status RigOptions::Validate() const {
  auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "rig options: " + what);
  };
  if (width < 16 || height < 16 || width > 8192 || height > 8192) {
    return bad("image size must be 16–8192 px, got " + std::to_string(width) + "x" +
               std::to_string(height));
  }
  if (!(focal_px > 0) || !std::isfinite(focal_px)) return bad("focal_px must be positive");
  if (!(baseline_m > 0) || !std::isfinite(baseline_m)) return bad("baseline_m must be positive");
  if (!pointer_origin_H.allFinite()) return bad("pointer origin must be finite");
  if (!(dot_sigma_1m_px > 0 && dot_sigma_min_px > 0 && dot_peak > 0 && dot_range_m > 0 &&
        dot_min_falloff > 0 && dot_peak_noise >= 0 && ir_noise_grey >= 0)) {
    return bad("dot and noise parameters must be positive");
  }
  return Status::Ok();
}

PinholeCamera RigOptions::Camera() const { return PinholeCamera::Centred(width, height, focal_px); }

Eigen::Isometry3d SimFrame::T_W_R() const { return T_W_C * Eigen::Translation3d(baseline_m, 0, 0); }

StereoRig::StereoRig(const World* world, RigOptions options, uint32_t seed)
    : world_(world), options_(std::move(options)), camera_(options_.Camera()), seed_(seed) {}

Eigen::Isometry3d StereoRig::LeftPose(const Eigen::Isometry3d& T_W_H) const {
  return T_W_H * Eigen::Translation3d(-0.5 * options_.baseline_m, 0, 0);
}
Eigen::Isometry3d StereoRig::RightPose(const Eigen::Isometry3d& T_W_H) const {
  return T_W_H * Eigen::Translation3d(0.5 * options_.baseline_m, 0, 0);
}
Eigen::Vector3d StereoRig::PointerOrigin(const Eigen::Isometry3d& T_W_H) const {
  return T_W_H * options_.pointer_origin_H;
}

void StereoRig::TraceLaser(const Eigen::Isometry3d& T_W_H, const Eigen::Vector3d* aim_W,
                           LaserTruth* laser) const {
  laser->origin_W = PointerOrigin(T_W_H);
  laser->hit = false;
  laser->visible[0] = laser->visible[1] = false;
  if (!laser->on || aim_W == nullptr) return;
  const Eigen::Vector3d direction = (*aim_W - laser->origin_W).normalized();
  const RayHit hit = world_->Cast(laser->origin_W, direction, 1e-6);
  if (!hit.hit()) return;
  laser->hit = true;
  laser->point_W = laser->origin_W + hit.t * direction;
  const Primitive& prim = world_->primitives()[hit.primitive];
  laser->class_id = prim.class_id;
  laser->object_id = prim.object_id;
  const Eigen::Isometry3d poses[2] = {LeftPose(T_W_H), RightPose(T_W_H)};
  for (int cam = 0; cam < 2; ++cam) {
    const Eigen::Vector3d p_C = poses[cam].inverse() * laser->point_W;
    if (p_C.z() <= 0.05) continue;
    laser->pixel[cam] = camera_.Project(p_C);
    const Eigen::Vector2d& px = laser->pixel[cam];
    if (px.x() < 0 || px.y() < 0 || px.x() > camera_.width - 1 || px.y() > camera_.height - 1) {
      continue;
    }
    // Occluded when anything lies between the camera and the dot (1 mm per 10 m tolerance).
    const Eigen::Vector3d c_W = poses[cam].translation();
    laser->visible[cam] = !world_->Cast(c_W, laser->point_W - c_W, 1e-6, 1.0 - 1e-4).hit();
  }
}

cv::Mat StereoRig::IrImage(const cv::Mat& radiance, const LaserTruth& laser, int cam,
                           double dot_depth, uint64_t index) const {
  const uint32_t salt = FrameSalt(seed_, index, cam);
  // The dot's radiance over its bounding window only (empty when the dot is not drawn), added to
  // the scene's radiance while quantising, so that the scene's radiance needs no copy.
  cv::Mat dot;
  int u0 = 0, v0 = 0;
  if (laser.hit && laser.visible[cam]) {
    const double sigma = std::max(options_.dot_sigma_min_px, options_.dot_sigma_1m_px / dot_depth);
    const double falloff =
        std::clamp(options_.dot_range_m / dot_depth, options_.dot_min_falloff, 1.0);
    const double peak = options_.dot_peak * falloff *
                        (1.0 + options_.dot_peak_noise * PixelNoise(0, 0, salt ^ 0xD07u));
    const Eigen::Vector2d& c = laser.pixel[cam];
    const int reach = static_cast<int>(std::ceil(4 * sigma));
    u0 = std::max(0, static_cast<int>(c.x()) - reach);
    const int u1 = std::min(radiance.cols - 1, static_cast<int>(c.x()) + reach + 1);
    v0 = std::max(0, static_cast<int>(c.y()) - reach);
    const int v1 = std::min(radiance.rows - 1, static_cast<int>(c.y()) + reach + 1);
    if (u1 >= u0 && v1 >= v0) dot.create(v1 - v0 + 1, u1 - u0 + 1, CV_32FC1);
    for (int v = v0; v < v0 + dot.rows; ++v) {
      float* row = dot.ptr<float>(v - v0);
      for (int u = u0; u < u0 + dot.cols; ++u) {
        const double r2 = (u - c.x()) * (u - c.x()) + (v - c.y()) * (v - c.y());
        row[u - u0] = static_cast<float>(peak * std::exp(-0.5 * r2 / (sigma * sigma)));
      }
    }
  }
  cv::Mat out(radiance.size(), CV_8UC1);
  const float noise = static_cast<float>(options_.ir_noise_grey);
  for (int v = 0; v < radiance.rows; ++v) {
    const float* in = radiance.ptr<float>(v);
    uchar* o = out.ptr<uchar>(v);
    const bool dot_row = v >= v0 && v < v0 + dot.rows;
    const float* dot_in = dot_row ? dot.ptr<float>(v - v0) : nullptr;
    for (int u = 0; u < radiance.cols; ++u) {
      float total = in[u];
      if (dot_in && u >= u0 && u < u0 + dot.cols) total += dot_in[u - u0];
      o[u] = cv::saturate_cast<uchar>(255.0f * total + noise * PixelNoise(u, v, salt));
    }
  }
  return out;
}

SimFrame StereoRig::Render(uint64_t index, int64_t stamp_ns, const Eigen::Isometry3d& T_W_H,
                           const LaserTruth& laser) const {
  SimFrame frame;
  frame.index = index;
  frame.stamp_ns = stamp_ns;
  frame.camera = camera_;
  frame.baseline_m = options_.baseline_m;
  frame.T_W_C = LeftPose(T_W_H);
  frame.laser = laser;
  const ViewRender left = world_->Render(camera_, frame.T_W_C);
  const ViewRender right = world_->Render(camera_, frame.T_W_R());
  frame.left_bgr = left.colour_bgr;
  frame.right_bgr = right.colour_bgr;
  frame.depth_m = left.depth_m;
  frame.right_depth_m = right.depth_m;
  frame.class_id = left.class_id;
  frame.hard_mask = left.hard_mask;
  frame.surface_id = left.surface_id;
  double depth[2] = {1, 1};
  if (laser.hit) {
    depth[0] = (frame.T_W_C.inverse() * laser.point_W).z();
    depth[1] = (frame.T_W_R().inverse() * laser.point_W).z();
  }
  frame.ir_left = IrImage(left.ir, laser, 0, depth[0], index);
  frame.ir_right = IrImage(right.ir, laser, 1, depth[1], index);
  return frame;
}

}  // namespace paintbrush::client::sim
