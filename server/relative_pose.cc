#include "server/relative_pose.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <opencv2/imgproc.hpp>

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

// The map's grey at pixel (u, v) of `bgr`, whose surface point is q with normal n; without the
// raycaster's Lambertian shade (0.25 + 0.75 |cos| of the normal and the viewing ray) when
// `shaded`.
float MapGreyAt(const cv::Mat& bgr, int u, int v, const Eigen::Vector3d& q,
                const Eigen::Vector3d& n, bool shaded) {
  const cv::Vec3b c = bgr.at<cv::Vec3b>(v, u);
  const float g = 0.114f * c[0] + 0.587f * c[1] + 0.299f * c[2];
  return shaded ? g / static_cast<float>(0.25 + 0.75 * std::abs(n.dot(q.normalized()))) : g;
}

// The keyframe points at the estimate `T_P_K` (keyframe to predicted camera) matched with the map
// by projection; only those within `max_m` of the map's plane.
std::vector<Match> MatchPoints(const cv::Mat& depth_m, const cv::Mat& bgr,
                               const PinholeCamera& camera, const Eigen::Isometry3d& T_P_K,
                               std::span<const KeyframePoint> points, double max_m, bool shaded) {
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
      m.map_grey = MapGreyAt(bgr, u, v, m.q, m.n, shaded);
    }
    matches.push_back(m);
  }
  return matches;
}

// The map's grey at one smoothing, with its gradients, for the photometric term.
struct GreyLevel {
  cv::Mat grey, gx, gy;  // CV_32FC1
  cv::Mat valid;         // CV_8UC1: the grey and its gradients have support here
};

// The map's grey at each pixel with a surface (CV_32FC1, 0 elsewhere) and where it is (CV_8UC1),
// without the raycaster's shade when `shaded`.
void MapGrey(const cv::Mat& depth_m, const cv::Mat& bgr, const PinholeCamera& camera, bool shaded,
             cv::Mat* grey, cv::Mat* valid) {
  *grey = cv::Mat::zeros(depth_m.size(), CV_32FC1);
  *valid = cv::Mat::zeros(depth_m.size(), CV_8UC1);
  if (bgr.size() != depth_m.size() || bgr.type() != CV_8UC3) return;
  for (int v = 0; v < depth_m.rows; ++v) {
    for (int u = 0; u < depth_m.cols; ++u) {
      Eigen::Vector3d q, n;
      if (!MapPointAndNormal(depth_m, camera, u, v, &q, &n)) continue;
      grey->at<float>(v, u) = MapGreyAt(bgr, u, v, q, n, shaded);
      valid->at<uint8_t>(v, u) = 1;
    }
  }
}

// `grey` smoothed by a Gaussian of `sigma_px` over its valid pixels only (normalised
// convolution), and its central-difference gradients where both neighbours are valid.
GreyLevel SmoothedGrey(const cv::Mat& grey, const cv::Mat& valid, double sigma_px) {
  GreyLevel level;
  cv::Mat weight;
  valid.convertTo(weight, CV_32FC1);
  if (sigma_px > 0) {
    cv::Mat sum, support;
    cv::GaussianBlur(grey.mul(weight), sum, cv::Size(), sigma_px);
    cv::GaussianBlur(weight, support, cv::Size(), sigma_px);
    level.valid = support > 0.3f;
    cv::divide(sum, cv::max(support, 1e-6f), level.grey);
  } else {
    level.grey = grey.clone();
    level.valid = valid > 0;
  }
  level.gx = cv::Mat::zeros(grey.size(), CV_32FC1);
  level.gy = cv::Mat::zeros(grey.size(), CV_32FC1);
  cv::Mat gradient_valid = cv::Mat::zeros(grey.size(), CV_8UC1);
  for (int v = 1; v + 1 < grey.rows; ++v) {
    for (int u = 1; u + 1 < grey.cols; ++u) {
      const auto ok = [&](int uu, int vv) { return level.valid.at<uint8_t>(vv, uu) != 0; };
      if (!(ok(u, v) && ok(u - 1, v) && ok(u + 1, v) && ok(u, v - 1) && ok(u, v + 1))) continue;
      level.gx.at<float>(v, u) =
          0.5f * (level.grey.at<float>(v, u + 1) - level.grey.at<float>(v, u - 1));
      level.gy.at<float>(v, u) =
          0.5f * (level.grey.at<float>(v + 1, u) - level.grey.at<float>(v - 1, u));
      gradient_valid.at<uint8_t>(v, u) = 1;
    }
  }
  level.valid = gradient_valid;
  return level;
}

// The map's grey and gradient at sub-pixel `px` (bilinear over four valid pixels); false where
// one is missing.
bool SampleGrey(const GreyLevel& level, const Eigen::Vector2d& px, float* grey,
                Eigen::Vector2d* gradient) {
  const int u0 = static_cast<int>(std::floor(px.x())), v0 = static_cast<int>(std::floor(px.y()));
  if (u0 < 0 || v0 < 0 || u0 + 1 >= level.grey.cols || v0 + 1 >= level.grey.rows) return false;
  const double fu = px.x() - u0, fv = px.y() - v0;
  double g = 0, gx = 0, gy = 0;
  for (int dv = 0; dv < 2; ++dv) {
    for (int du = 0; du < 2; ++du) {
      if (level.valid.at<uint8_t>(v0 + dv, u0 + du) == 0) return false;
      const double w = (du ? fu : 1 - fu) * (dv ? fv : 1 - fv);
      g += w * level.grey.at<float>(v0 + dv, u0 + du);
      gx += w * level.gx.at<float>(v0 + dv, u0 + du);
      gy += w * level.gy.at<float>(v0 + dv, u0 + du);
    }
  }
  *grey = static_cast<float>(g);
  *gradient = {gx, gy};
  return true;
}

using Normal6 = Eigen::Matrix<double, 6, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;

// Adds the point-to-plane terms of `matches` to the normal equations, weighted 1 / sigma^2.
void AddGeometry(const std::vector<Match>& matches, double sigma_m, Normal6* H, Vector6* b) {
  const double w = 1.0 / (sigma_m * sigma_m);
  for (const Match& m : matches) {
    Vector6 J;
    J << m.p.cross(m.n), m.n;
    *H += w * J * J.transpose();
    *b -= w * J * m.n.dot(m.p - m.q);
  }
}

// Adds the photometric terms: each match's grey, under the affine brightness change that best
// maps the keyframe's grey onto the map's, against the map's grey at its projection (Huber
// weighted at 2 sigma). Nothing when too few matches see the map's grey.
void AddGrey(const std::vector<Match>& matches, const GreyLevel& level, const PinholeCamera& camera,
             double sigma, Normal6* H, Vector6* b) {
  struct Sample {
    const Match* m;
    float map_grey;
    Eigen::Vector2d gradient;
  };
  std::vector<Sample> samples;
  samples.reserve(matches.size());
  for (const Match& m : matches) {
    Sample s{&m, 0, {}};
    if (SampleGrey(level, camera.Project(m.p), &s.map_grey, &s.gradient)) samples.push_back(s);
  }
  if (samples.size() < 20) return;
  // map_grey ~ gain * grey + bias, by least squares.
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const Sample& s : samples) {
    sx += s.m->grey, sy += s.map_grey, sxx += s.m->grey * s.m->grey, sxy += s.m->grey * s.map_grey;
  }
  const double n = static_cast<double>(samples.size()), var = sxx - sx * sx / n;
  if (!(var > 1e-6 * n)) return;
  const double gain = (sxy - sx * sy / n) / var, bias = (sy - gain * sx) / n;
  if (!(gain > 0.1)) return;  // no positive relation: the appearance says nothing
  const double w = 1.0 / (sigma * sigma), huber = 2 * sigma;
  for (const Sample& s : samples) {
    const Eigen::Vector3d& p = s.m->p;
    const double r = s.map_grey - (gain * s.m->grey + bias);
    // d(pixel)/d(point) transposed times the map's gradient: the grey's change per point motion.
    const double iz = 1.0 / p.z();
    const Eigen::Vector3d g(
        camera.fx * iz * s.gradient.x(), camera.fy * iz * s.gradient.y(),
        -iz * iz * (camera.fx * p.x() * s.gradient.x() + camera.fy * p.y() * s.gradient.y()));
    Vector6 J;
    J << p.cross(g), g;
    const double robust = std::abs(r) <= huber ? 1.0 : huber / std::abs(r);
    *H += w * robust * J * J.transpose();
    *b -= w * robust * J * r;
  }
}

// The small motion that solves the normal equations, applied on the left of T_P_K.
Eigen::Isometry3d SolveStep(const Normal6& H, const Vector6& b) {
  const Vector6 x = H.ldlt().solve(b);
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  if (!x.allFinite()) return step;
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

// The map's raycast as the registration reads it.
struct MapImages {
  const cv::Mat& depth_m;
  const cv::Mat& bgr;
  const PinholeCamera& camera;
  std::vector<GreyLevel> levels;  // the photometric term's, coarse to fine
};

// Gauss-Newton from `T_P_K` (keyframe to predicted camera): point-to-plane, plus the photometric
// term coarse to fine.
Eigen::Isometry3d Refine(const MapImages& map, std::span<const KeyframePoint> points,
                         const RegistrationOptions& options, Eigen::Isometry3d T_P_K) {
  for (int i = 0; i < options.iterations; ++i) {
    // The matching distance shrinks from max_distance_m to inlier_m over the iterations.
    const double t = options.iterations > 1 ? static_cast<double>(i) / (options.iterations - 1) : 1;
    const double max_m = options.max_distance_m * (1 - t) + options.inlier_m * t;
    const std::vector<Match> matches = MatchPoints(map.depth_m, map.bgr, map.camera, T_P_K, points,
                                                   max_m, options.map_colour_shaded);
    if (matches.size() < 6) break;
    Normal6 H = Normal6::Zero();
    Vector6 b = Vector6::Zero();
    AddGeometry(matches, options.geometry_sigma_m, &H, &b);
    if (!map.levels.empty()) {
      const size_t level =
          std::min(map.levels.size() - 1, i * map.levels.size() / options.iterations);
      AddGrey(matches, map.levels[level], map.camera, options.grey_sigma, &H, &b);
    }
    T_P_K = SolveStep(H, b) * T_P_K;
  }
  return T_P_K;
}

// Inliers, residual and appearance of the keyframe at `T_P_K`.
Registration Score(const MapImages& map, std::span<const KeyframePoint> points,
                   const RegistrationOptions& options, const Eigen::Isometry3d& T_P_K) {
  Registration out;
  const std::vector<Match> inliers = MatchPoints(map.depth_m, map.bgr, map.camera, T_P_K, points,
                                                 options.inlier_m, options.map_colour_shaded);
  double sum = 0;
  for (const Match& m : inliers) sum += std::pow(m.n.dot(m.p - m.q), 2);
  out.inliers = static_cast<int>(inliers.size());
  out.rms_m = inliers.empty() ? 0 : std::sqrt(sum / inliers.size());
  out.grey_ncc = GreyNcc(inliers);
  return out;
}

}  // namespace

Registration RegisterKeyframe(const cv::Mat& map_depth_m, const cv::Mat& map_bgr,
                              const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C_predicted,
                              std::span<const KeyframePoint> points,
                              const RegistrationOptions& options) {
  const int with_depth = static_cast<int>(std::count_if(
      points.begin(), points.end(), [](const KeyframePoint& p) { return p.p_C.z() > 0; }));
  if (map_depth_m.type() != CV_32FC1 || map_depth_m.cols != camera.width ||
      map_depth_m.rows != camera.height) {
    Registration out;
    out.points = with_depth;
    out.T_W_C = T_W_C_predicted;
    return out;
  }
  MapImages map{map_depth_m, map_bgr, camera, {}};
  Eigen::Isometry3d T_P_K = Refine(map, points, options, Eigen::Isometry3d::Identity());
  Registration out = Score(map, points, options, T_P_K);
  if (!options.grey_blur_px.empty()) {
    // The blurs are for a 320-pixel-wide image: the same angles at other sizes.
    const double scale = camera.width / 320.0;
    cv::Mat grey, grey_valid;
    MapGrey(map_depth_m, map_bgr, camera, options.map_colour_shaded, &grey, &grey_valid);
    for (const double sigma : options.grey_blur_px) {
      map.levels.push_back(SmoothedGrey(grey, grey_valid, sigma * scale));
    }
    // With the grey as well; kept when it ends with more inliers that look like the map (the grey
    // can also pull towards a wrong place where the map's colours are poor).
    const Eigen::Isometry3d T_P_K_grey =
        Refine(map, points, options, Eigen::Isometry3d::Identity());
    const Registration with_grey = Score(map, points, options, T_P_K_grey);
    if (with_grey.inliers * std::max(0.0, with_grey.grey_ncc) >=
        out.inliers * std::max(0.0, out.grey_ncc)) {
      out = with_grey;
      T_P_K = T_P_K_grey;
    }
  }
  out.points = with_depth;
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
