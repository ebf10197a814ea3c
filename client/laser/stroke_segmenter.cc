#include "client/laser/stroke_segmenter.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <string>
#include <utility>

namespace paintbrush::client::laser {

Status StrokeOptions::Validate() const {
  if (!(max_gap_s > 0 && max_jump_m >= 0 && min_points >= 1 && tap_max_s > 0 &&
        tap_max_radius_m > 0 && circle_max_closure > 0 && circle_min_turn_rad > 0 &&
        circle_max_radius_spread > 0)) {
    return Status(StatusCode::kInvalidArgument,
                  "StrokeOptions: gap, tap and circle limits must be positive, max_jump_m ≥ 0, "
                  "min_points ≥ 1");
  }
  return Status::Ok();
}

const char* GestureName(Gesture gesture) {
  switch (gesture) {
    case Gesture::kStroke:
      return "stroke";
    case Gesture::kTap:
      return "tap";
    case Gesture::kCircle:
      return "circle";
  }
  return "unknown";
}

StrokeSegmenter::StrokeSegmenter(const StrokeOptions& options) : options_(options) {}

void StrokeSegmenter::AddPoint(int64_t stamp_ns, const Eigen::Vector3d& point_W) {
  if (!open_.empty()) {
    const TrackPoint& last = open_.back();
    if ((stamp_ns - last.stamp_ns) * 1e-9 > options_.max_gap_s ||
        (options_.max_jump_m > 0 && (point_W - last.point_W).norm() > options_.max_jump_m)) {
      Close();
    }
  }
  open_.push_back({stamp_ns, point_W});
}

void StrokeSegmenter::AddMiss(int64_t stamp_ns) {
  if (!open_.empty() && (stamp_ns - open_.back().stamp_ns) * 1e-9 > options_.max_gap_s) Close();
}

void StrokeSegmenter::Flush() { Close(); }

std::vector<PointerStroke> StrokeSegmenter::TakeFinished() {
  std::vector<PointerStroke> out;
  out.swap(finished_);
  return out;
}

void StrokeSegmenter::Close() {
  if (static_cast<int>(open_.size()) >= options_.min_points) {
    PointerStroke stroke;
    stroke.id = next_id_++;
    stroke.start_ns = open_.front().stamp_ns;
    stroke.end_ns = open_.back().stamp_ns;
    for (size_t i = 1; i < open_.size(); ++i) {
      stroke.length_m += (open_[i].point_W - open_[i - 1].point_W).norm();
    }
    stroke.gesture = Classify(open_);
    stroke.points = std::move(open_);
    finished_.push_back(std::move(stroke));
  }
  open_.clear();
}

Gesture StrokeSegmenter::Classify(const std::vector<TrackPoint>& points) const {
  if (points.size() < 2) return Gesture::kTap;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const TrackPoint& p : points) centroid += p.point_W;
  centroid /= static_cast<double>(points.size());
  double max_radius = 0;
  for (const TrackPoint& p : points)
    max_radius = std::max(max_radius, (p.point_W - centroid).norm());
  const double duration_s = (points.back().stamp_ns - points.front().stamp_ns) * 1e-9;
  if (duration_s <= options_.tap_max_s && max_radius <= options_.tap_max_radius_m) {
    return Gesture::kTap;
  }
  if (points.size() < 8) return Gesture::kStroke;

  // Circle: in the plane of the two main directions, the angle around the centroid.
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const TrackPoint& p : points) {
    const Eigen::Vector3d d = p.point_W - centroid;
    covariance += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance);
  const Eigen::Vector3d a = solver.eigenvectors().col(2), b = solver.eigenvectors().col(1);
  double turn = 0, previous = 0, sum_r = 0, sum_r2 = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d d = points[i].point_W - centroid;
    const double x = d.dot(a), y = d.dot(b);
    const double angle = std::atan2(y, x);
    const double r = std::hypot(x, y);
    sum_r += r;
    sum_r2 += r * r;
    if (i > 0) {
      double step = angle - previous;
      while (step > M_PI) step -= 2 * M_PI;
      while (step < -M_PI) step += 2 * M_PI;
      turn += step;
    }
    previous = angle;
  }
  const double n = static_cast<double>(points.size());
  const double mean_r = sum_r / n;
  const double spread = std::sqrt(std::max(0.0, sum_r2 / n - mean_r * mean_r));
  const double closure = (points.back().point_W - points.front().point_W).norm();
  if (mean_r > 0 && std::abs(turn) >= options_.circle_min_turn_rad &&
      closure <= options_.circle_max_closure * mean_r &&
      spread <= options_.circle_max_radius_spread * mean_r) {
    return Gesture::kCircle;
  }
  return Gesture::kStroke;
}

}  // namespace paintbrush::client::laser
