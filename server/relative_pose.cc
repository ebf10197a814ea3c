#include "server/relative_pose.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>

namespace paintbrush::server {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The map's surface point and normal at pixel (u, v) of the raycast (camera frame of the
// prediction); false where a neighbour has no surface or the depth jumps.
bool MapPointAndNormal(const cv::Mat& depth_m, const PinholeCamera& camera, int u, int v,
                       Eigen::Vector3d* point, Eigen::Vector3d* normal) {
  if (u < 1 || v < 1 || u + 1 >= depth_m.cols || v + 1 >= depth_m.rows) return false;
  const float z = depth_m.at<float>(v, u), zr = depth_m.at<float>(v, u + 1),
              zd = depth_m.at<float>(v + 1, u);
  if (!(z > 0 && zr > 0 && zd > 0)) return false;
  if (std::abs(zr - z) > 0.1f * z || std::abs(zd - z) > 0.1f * z) return false;
  *point = camera.Unproject(u, v, z);
  const Eigen::Vector3d n =
      (camera.Unproject(u + 1, v, zr) - *point).cross(camera.Unproject(u, v + 1, zd) - *point);
  if (!(n.norm() > 1e-12)) return false;
  *normal = n.normalized();
  return true;
}

// One match of a keyframe point with the map, in the predicted camera frame.
struct Match {
  Eigen::Vector3d p;  // the keyframe point at the current estimate
  Eigen::Vector3d q, n;
  float grey = 0, map_grey = 0;
};

// The keyframe points at the estimate `T_P_K` (keyframe to predicted camera) matched with the map
// by projection; only those within `max_m` of the map's plane.
std::vector<Match> MatchPoints(const cv::Mat& depth_m, const cv::Mat& bgr,
                               const PinholeCamera& camera, const Eigen::Isometry3d& T_P_K,
                               std::span<const KeyframePoint> points, double max_m) {
  std::vector<Match> matches;
  for (const KeyframePoint& kp : points) {
    if (!(kp.p_C.z() > 0)) continue;
    Match m;
    m.p = T_P_K * kp.p_C.cast<double>();
    if (!(m.p.z() > 0.05)) continue;
    const Eigen::Vector2d px = camera.Project(m.p);
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    if (!MapPointAndNormal(depth_m, camera, u, v, &m.q, &m.n)) continue;
    if (std::abs(m.n.dot(m.p - m.q)) > max_m || (m.p - m.q).norm() > 2 * max_m) continue;
    m.grey = kp.grey;
    if (bgr.size() == depth_m.size() && bgr.type() == CV_8UC3) {
      const cv::Vec3b c = bgr.at<cv::Vec3b>(v, u);
      m.map_grey = 0.114f * c[0] + 0.587f * c[1] + 0.299f * c[2];
    }
    matches.push_back(m);
  }
  return matches;
}

// One Gauss-Newton step of point-to-plane ICP: the small motion that best moves the points onto
// their planes, applied on the left of T_P_K.
Eigen::Isometry3d PointToPlaneStep(const std::vector<Match>& matches) {
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
  for (const Match& m : matches) {
    Eigen::Matrix<double, 6, 1> J;
    J << m.p.cross(m.n), m.n;
    const double r = m.n.dot(m.p - m.q);
    H += J * J.transpose();
    b -= J * r;
  }
  const Eigen::Matrix<double, 6, 1> x = H.ldlt().solve(b);
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  const double angle = x.head<3>().norm();
  if (angle > 1e-12) {
    step.linear() = Eigen::AngleAxisd(angle, x.head<3>() / angle).toRotationMatrix();
  }
  step.translation() = x.tail<3>();
  return step;
}

double GreyNcc(const std::vector<Match>& inliers) {
  if (inliers.size() < 2) return -1;
  double ma = 0, mb = 0;
  for (const Match& m : inliers) {
    ma += m.grey;
    mb += m.map_grey;
  }
  ma /= inliers.size();
  mb /= inliers.size();
  double ab = 0, aa = 0, bb = 0;
  for (const Match& m : inliers) {
    ab += (m.grey - ma) * (m.map_grey - mb);
    aa += (m.grey - ma) * (m.grey - ma);
    bb += (m.map_grey - mb) * (m.map_grey - mb);
  }
  return aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : -1;
}

}  // namespace

Registration RegisterKeyframe(const cv::Mat& map_depth_m, const cv::Mat& map_bgr,
                              const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C_predicted,
                              std::span<const KeyframePoint> points,
                              const RegistrationOptions& options) {
  Registration out;
  out.points = static_cast<int>(std::count_if(
      points.begin(), points.end(), [](const KeyframePoint& p) { return p.p_C.z() > 0; }));
  if (map_depth_m.type() != CV_32FC1 || map_depth_m.cols != camera.width ||
      map_depth_m.rows != camera.height) {
    out.T_W_C = T_W_C_predicted;
    return out;
  }
  Eigen::Isometry3d T_P_K = Eigen::Isometry3d::Identity();  // keyframe to predicted camera
  for (int i = 0; i < options.iterations; ++i) {
    // The matching distance shrinks from max_distance_m to inlier_m over the iterations.
    const double t = options.iterations > 1 ? static_cast<double>(i) / (options.iterations - 1) : 1;
    const double max_m = options.max_distance_m * (1 - t) + options.inlier_m * t;
    const std::vector<Match> matches =
        MatchPoints(map_depth_m, map_bgr, camera, T_P_K, points, max_m);
    if (matches.size() < 6) break;
    T_P_K = PointToPlaneStep(matches) * T_P_K;
  }
  const std::vector<Match> inliers =
      MatchPoints(map_depth_m, map_bgr, camera, T_P_K, points, options.inlier_m);
  double sum = 0;
  for (const Match& m : inliers) sum += std::pow(m.n.dot(m.p - m.q), 2);
  out.inliers = static_cast<int>(inliers.size());
  out.rms_m = inliers.empty() ? 0 : std::sqrt(sum / inliers.size());
  out.grey_ncc = GreyNcc(inliers);
  out.T_W_C = T_W_C_predicted * T_P_K;
  return out;
}

double TranslationBetween(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

double DegreesBetween(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180.0 / kPi;
}

VerifyOptions BoundsAfterWalking(double walked_m, const VerifyOptions& base,
                                 const DriftModel& drift) {
  VerifyOptions options = base;
  const double walked = std::max(0.0, walked_m);
  options.max_correction_m += drift.share_of_distance * walked;
  options.max_correction_deg += drift.deg_per_m * walked;
  return options;
}

Verdict VerifyRegistration(const Registration& r, const Eigen::Isometry3d& T_W_C_predicted,
                           const VerifyOptions& options) {
  Verdict verdict;
  verdict.correction_m = TranslationBetween(r.T_W_C, T_W_C_predicted);
  verdict.correction_deg = DegreesBetween(r.T_W_C, T_W_C_predicted);
  const auto reject = [&](std::string why) {
    verdict.reason = std::move(why);
    return verdict;
  };
  if (r.inliers < options.min_inliers) {
    return reject(std::to_string(r.inliers) + " inliers, fewer than " +
                  std::to_string(options.min_inliers));
  }
  if (r.inliers < options.min_inlier_share * r.points) {
    return reject(std::to_string(r.inliers) + " of " + std::to_string(r.points) +
                  " points are inliers");
  }
  if (r.rms_m > options.max_rms_m) return reject("residual " + std::to_string(r.rms_m) + " m");
  if (r.grey_ncc < options.min_grey_ncc) {
    return reject("the keyframe's grey does not match the map's (NCC " +
                  std::to_string(r.grey_ncc) + ")");
  }
  if (verdict.correction_m > options.max_correction_m ||
      verdict.correction_deg > options.max_correction_deg) {
    return reject("a correction of " + std::to_string(verdict.correction_m) + " m, " +
                  std::to_string(verdict.correction_deg) + " deg is more than drift explains");
  }
  verdict.accepted = true;
  verdict.reason = std::to_string(r.inliers) + " inliers, residual " +
                   std::to_string(r.rms_m * 100) + " cm, NCC " + std::to_string(r.grey_ncc);
  return verdict;
}

Eigen::Isometry3d StepTowards(const Eigen::Isometry3d& from, const Eigen::Isometry3d& to,
                              double max_m, double max_deg) {
  const double dt = TranslationBetween(from, to), dr = DegreesBetween(from, to);
  double f = 1.0;
  if (dt > max_m) f = std::min(f, max_m / dt);
  if (dr > max_deg) f = std::min(f, max_deg / dr);
  if (f >= 1.0) return to;
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(from.linear())
                     .slerp(f, Eigen::Quaterniond(to.linear()))
                     .toRotationMatrix();
  out.translation() = from.translation() + f * (to.translation() - from.translation());
  return out;
}

}  // namespace paintbrush::server
