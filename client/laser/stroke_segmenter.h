// 3D point tracks of the laser dot (world frame, time-stamped) cut into strokes, each classified
// as a simple gesture: a tap (short and nearly still), a circle (a closed loop that turns once
// around its centre) or a plain stroke. A track ends when the dot has been missing for longer
// than max_gap_s (the beam may sweep over the sky or off an object's edge within a stroke, so
// short gaps and jumps in depth do not end it) or, when enabled, jumps farther than max_jump_m.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "common/status.h"

namespace paintbrush::client::laser {

struct StrokeOptions {
  // A gap in the track (no point) longer than this ends the stroke.
  double max_gap_s = 1.0;
  // A jump between consecutive points larger than this (m) also ends it; 0: never.
  double max_jump_m = 0;
  // Strokes with fewer points are dropped as noise.
  int min_points = 3;
  // Tap: at most tap_max_s long and every point within tap_max_radius_m of the centroid.
  double tap_max_s = 0.6;
  double tap_max_radius_m = 0.04;
  // Circle: start and end within circle_max_closure × the mean radius, the points turn at least
  // circle_min_turn_rad around the centroid (in the best-fit plane), and the radius varies by at
  // most circle_max_radius_spread (standard deviation / mean).
  double circle_max_closure = 0.6;
  double circle_min_turn_rad = 1.7 * 3.14159265358979;
  double circle_max_radius_spread = 0.35;

  Status Validate() const;  // INVALID_ARGUMENT naming the first bad field
};

enum class Gesture { kStroke, kTap, kCircle };
const char* GestureName(Gesture gesture);

struct TrackPoint {
  int64_t stamp_ns = 0;
  Eigen::Vector3d point_W = Eigen::Vector3d::Zero();
};

struct PointerStroke {
  int id = 0;  // 0, 1, ... in the order strokes end
  int64_t start_ns = 0, end_ns = 0;
  Gesture gesture = Gesture::kStroke;
  double length_m = 0;  // along the track
  std::vector<TrackPoint> points;
};

// NOT thread safe.
class StrokeSegmenter {
 public:
  explicit StrokeSegmenter(const StrokeOptions& options = {});

  // A triangulated dot at `stamp_ns` (stamps increasing).
  void AddPoint(int64_t stamp_ns, const Eigen::Vector3d& point_W);
  // A frame without a dot: ends the open stroke once the gap is long enough.
  void AddMiss(int64_t stamp_ns);
  // Ends the open stroke now (end of the recording).
  void Flush();
  // Strokes finished since the last call, oldest first.
  std::vector<PointerStroke> TakeFinished();
  bool has_open_stroke() const { return !open_.empty(); }

  // The gesture of a finished point track.
  Gesture Classify(const std::vector<TrackPoint>& points) const;

 private:
  void Close();

  const StrokeOptions options_;
  std::vector<TrackPoint> open_;
  std::vector<PointerStroke> finished_;
  int next_id_ = 0;
};

}  // namespace paintbrush::client::laser
