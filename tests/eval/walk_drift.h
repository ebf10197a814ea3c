// Odometry drift along a walk, as the vo and street suites of paintbrush-eval report it. Header
// only (the eval suites are separate files of one program with no library of their own).
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

namespace paintbrush::bench {

struct WalkDrift {
  double drift_percent = NAN;    // KITTI-style: mean translation error per segment length
  double rot_deg_per_m = NAN;    // the same for the rotation
  double end_drift_percent = 0;  // end-point error over the whole distance walked
  int segments = 0;
};

// Drift of `estimate` against `truth` (one pose per frame) over segments of segment_m starting
// every `start_every` frames; walked[i] is the distance walked up to frame i.
inline WalkDrift DriftOf(const std::vector<Eigen::Isometry3d>& truth,
                         const std::vector<Eigen::Isometry3d>& estimate,
                         const std::vector<double>& walked, double segment_m,
                         size_t start_every = 10) {
  WalkDrift drift;
  if (truth.empty()) return drift;
  double sum_t = 0, sum_r = 0;
  for (size_t i = 0; i < truth.size(); i += start_every) {
    size_t j = i;
    while (j < truth.size() && walked[j] - walked[i] < segment_m) ++j;
    if (j >= truth.size()) break;
    const double length = walked[j] - walked[i];
    const Eigen::Isometry3d gt = truth[i].inverse() * truth[j];
    const Eigen::Isometry3d est = estimate[i].inverse() * estimate[j];
    const Eigen::Isometry3d error = gt.inverse() * est;
    sum_t += error.translation().norm() / length;
    sum_r += Eigen::AngleAxisd(error.linear()).angle() * 180.0 / M_PI / length;
    ++drift.segments;
  }
  if (drift.segments > 0) {
    drift.drift_percent = 100.0 * sum_t / drift.segments;
    drift.rot_deg_per_m = sum_r / drift.segments;
  }
  const double end_error = (estimate.back().translation() - truth.back().translation()).norm();
  drift.end_drift_percent = walked.back() > 0 ? 100.0 * end_error / walked.back() : 0.0;
  return drift;
}

}  // namespace paintbrush::bench
