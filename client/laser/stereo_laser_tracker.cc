#include "client/laser/stereo_laser_tracker.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>
#include <string>

namespace paintbrush::client::laser {
namespace {

Eigen::Matrix3d Intrinsics(const PinholeCamera& c) {
  Eigen::Matrix3d K;
  K << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1;
  return K;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Fundamental matrix with x_Rᵀ F x_L = 0.
Eigen::Matrix3d Fundamental(const StereoGeometry& g) {
  const Eigen::Isometry3d T_R_L = g.T_L_R.inverse();
  const Eigen::Matrix3d E = Skew(T_R_L.translation()) * T_R_L.linear();
  return Intrinsics(g.right).inverse().transpose() * E * Intrinsics(g.left).inverse();
}

double LineDistance(const Eigen::Vector3d& line, const Eigen::Vector2d& x) {
  const double n = line.head<2>().norm();
  return n > 0 ? std::abs(line.dot(x.homogeneous())) / n : 0.0;
}

}  // namespace

Status StereoLaserOptions::Validate() const {
  if (Status s = tracker.Validate(); !s.ok()) return s;
  if (!(max_epipolar_px > 0 && min_depth_m > 0 && max_depth_m > min_depth_m)) {
    return Status(StatusCode::kInvalidArgument,
                  "StereoLaserOptions: need max_epipolar_px > 0 and 0 < min_depth_m < max_depth_m");
  }
  return Status::Ok();
}

StereoGeometry StereoGeometry::Rectified(const PinholeCamera& camera, double baseline_m) {
  StereoGeometry g;
  g.left = g.right = camera;
  g.T_L_R.translation() = Eigen::Vector3d(baseline_m, 0, 0);
  return g;
}

double EpipolarDistancePx(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                          const Eigen::Vector2d& right_px) {
  const Eigen::Matrix3d F = Fundamental(geometry);
  const double in_right = LineDistance(F * left_px.homogeneous(), right_px);
  const double in_left = LineDistance(F.transpose() * right_px.homogeneous(), left_px);
  return 0.5 * (in_right + in_left);
}

Eigen::Vector3d TriangulateLinear(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                                  const Eigen::Vector2d& right_px) {
  Eigen::Matrix<double, 3, 4> P_L = Eigen::Matrix<double, 3, 4>::Zero();
  P_L.leftCols<3>() = Intrinsics(geometry.left);
  const Eigen::Isometry3d T_R_L = geometry.T_L_R.inverse();
  const Eigen::Matrix3d K_R = Intrinsics(geometry.right);
  Eigen::Matrix<double, 3, 4> P_R;
  P_R.leftCols<3>() = K_R * T_R_L.linear();
  P_R.col(3) = K_R * T_R_L.translation();
  Eigen::Matrix4d A;
  A.row(0) = left_px.x() * P_L.row(2) - P_L.row(0);
  A.row(1) = left_px.y() * P_L.row(2) - P_L.row(1);
  A.row(2) = right_px.x() * P_R.row(2) - P_R.row(0);
  A.row(3) = right_px.y() * P_R.row(2) - P_R.row(1);
  // Inhomogeneous form (X = (x, 1), the point is finite): least squares on the four equations,
  // each scaled to unit norm so that both cameras weigh the same.
  Eigen::Matrix3d N = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (int r = 0; r < 4; ++r) {
    const double norm = A.row(r).norm();
    if (norm <= 0) continue;
    const Eigen::Vector3d a(A(r, 0) / norm, A(r, 1) / norm, A(r, 2) / norm);
    N += a * a.transpose();
    b -= a * (A(r, 3) / norm);
  }
  return N.ldlt().solve(b);
}

Result<StereoLaserTracker> StereoLaserTracker::Create(const StereoGeometry& geometry,
                                                      const StereoLaserOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = ValidateCamera(geometry.left); !s.ok()) return s;
  if (Status s = ValidateCamera(geometry.right); !s.ok()) return s;
  if (Status s = ValidateRigid(geometry.T_L_R); !s.ok()) return s;
  if (geometry.T_L_R.translation().norm() <= 0) {
    return Status(StatusCode::kInvalidArgument, "StereoLaserTracker: the baseline is zero");
  }
  return StereoLaserTracker(geometry, options);
}

StereoLaserTracker::StereoLaserTracker(const StereoGeometry& geometry,
                                       const StereoLaserOptions& options)
    : geometry_(geometry), options_(options), left_(options.tracker), right_(options.tracker) {}

void StereoLaserTracker::Reset() {
  left_.Reset();
  right_.Reset();
}

bool StereoLaserTracker::Consistent(const Eigen::Vector2d& left_px,
                                    const Eigen::Vector2d& right_px, Eigen::Vector3d* point_C,
                                    double* epipolar_px) const {
  *epipolar_px = EpipolarDistancePx(geometry_, left_px, right_px);
  if (*epipolar_px > options_.max_epipolar_px) return false;
  *point_C = TriangulateLinear(geometry_, left_px, right_px);
  return point_C->allFinite() && point_C->z() >= options_.min_depth_m &&
         point_C->z() <= options_.max_depth_m;
}

cv::Rect StereoLaserTracker::EpipolarBand(bool into_right, const Eigen::Vector2d& px) const {
  // The segment of the other camera's epipolar line between the depth limits, and 3 px around.
  const PinholeCamera& from = into_right ? geometry_.left : geometry_.right;
  const PinholeCamera& to = into_right ? geometry_.right : geometry_.left;
  const Eigen::Isometry3d T_to_from = into_right ? geometry_.T_L_R.inverse() : geometry_.T_L_R;
  const Eigen::Vector2d a = to.Project(T_to_from * from.Unproject(px.x(), px.y(), options_.min_depth_m));
  const Eigen::Vector2d b = to.Project(T_to_from * from.Unproject(px.x(), px.y(), options_.max_depth_m));
  if (!a.allFinite() || !b.allFinite()) return {};
  const double pad = options_.max_epipolar_px + 2;
  const double u0 = std::max(-1.0, std::min(a.x(), b.x()) - pad);
  const double u1 = std::min(to.width + 1.0, std::max(a.x(), b.x()) + pad);
  const double v0 = std::max(-1.0, std::min(a.y(), b.y()) - pad);
  const double v1 = std::min(to.height + 1.0, std::max(a.y(), b.y()) + pad);
  if (u1 <= u0 || v1 <= v0) return {};
  return {static_cast<int>(u0), static_cast<int>(v0), static_cast<int>(u1 - u0) + 1,
          static_cast<int>(v1 - v0) + 1};
}

LaserMeasurement StereoLaserTracker::Track(const cv::Mat& ir_left, const cv::Mat& ir_right,
                                           const Eigen::Isometry3d& T_W_C, int64_t stamp_ns) {
  LaserMeasurement m;
  m.stamp_ns = stamp_ns;
  m.left = left_.Track(ir_left, stamp_ns);
  m.right = right_.Track(ir_right, stamp_ns);
  Eigen::Vector3d point_C;
  double epipolar = 0;
  bool have_pair = m.left.found && m.right.found &&
                   Consistent(m.left.pixel, m.right.pixel, &point_C, &epipolar);
  if (m.left.found && m.right.found) m.epipolar_px = epipolar;
  if (!have_pair) {
    // Joint re-detection: dot-like blobs where each tracker would look and along the epipolar
    // bands of the other camera's blobs; the consistent pair nearest the predictions wins.
    using Candidate = DotTracker::Candidate;
    std::vector<Candidate> left = left_.Candidates(ir_left), right = right_.Candidates(ir_right);
    if (m.left.found) left.push_back({m.left.pixel, m.left.peak_grey, 0, m.left.area_px});
    if (m.right.found) right.push_back({m.right.pixel, m.right.peak_grey, 0, m.right.area_px});
    const size_t left_own = left.size(), right_own = right.size();
    for (size_t i = 0; i < std::min<size_t>(left_own, 4); ++i) {
      for (const Candidate& c : right_.CandidatesIn(ir_right, EpipolarBand(true, left[i].pixel))) {
        right.push_back(c);
      }
    }
    for (size_t i = 0; i < std::min<size_t>(right_own, 4); ++i) {
      for (const Candidate& c : left_.CandidatesIn(ir_left, EpipolarBand(false, right[i].pixel))) {
        left.push_back(c);
      }
    }
    const bool left_idle = left_.state() == DotState::kIdle;
    const bool right_idle = right_.state() == DotState::kIdle;
    double best_cost = std::numeric_limits<double>::infinity();
    const Candidate* best_left = nullptr;
    const Candidate* best_right = nullptr;
    for (const Candidate& l : left) {
      for (const Candidate& r : right) {
        Eigen::Vector3d p;
        double e = 0;
        if (!Consistent(l.pixel, r.pixel, &p, &e)) continue;
        double cost = -1e-3 * (l.contrast + r.contrast);  // ties: the brighter pair
        // Gate: a tracking camera's dot stays near its prediction.
        const double gate = options_.tracker.max_redetect_radius_px;
        if (!left_idle) {
          const double d = (l.pixel - left_.Prediction()).norm();
          if (d > gate) continue;
          cost += d;
        }
        if (!right_idle) {
          const double d = (r.pixel - right_.Prediction()).norm();
          if (d > gate) continue;
          cost += d;
        }
        if (cost < best_cost) {
          best_cost = cost;
          best_left = &l;
          best_right = &r;
          point_C = p;
          epipolar = e;
        }
      }
    }
    // With both trackers idle, only a pair that starts in the central rectangle initialises.
    if (best_left != nullptr && left_idle && right_idle && left_own == 0) best_left = nullptr;
    if (best_left == nullptr) {
      m.epipolar_rejected = m.left.found && m.right.found;
      left_.Reject();
      right_.Reject();
      m.left.state = left_.state();
      m.right.state = right_.state();
      return m;
    }
    left_.Accept(best_left->pixel);
    right_.Accept(best_right->pixel);
    m.left.found = m.right.found = true;
    m.left.redetected = m.right.redetected = true;
    m.left.pixel = best_left->pixel;
    m.right.pixel = best_right->pixel;
    m.left.state = m.right.state = DotState::kTracking;
    m.epipolar_px = epipolar;
  }
  m.has_point = true;
  m.point_C = point_C;
  m.point_W = T_W_C * m.point_C;
  left_.SetExpectedDepth(m.point_C.z());
  right_.SetExpectedDepth((geometry_.T_L_R.inverse() * m.point_C).z());
  return m;
}

}  // namespace paintbrush::client::laser
