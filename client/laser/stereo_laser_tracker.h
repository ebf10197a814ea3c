// The laser pointer in 3D: one DotTracker per IR camera, a pair check against the epipolar
// constraint (a pair that violates it, or triangulates outside the depth range, is rejected; the
// dot is then re-detected jointly: dot-like blobs near each tracker's prediction and along the
// epipolar bands of the other camera's blobs, the consistent pair nearest the predictions; none:
// no point this frame and both trackers re-detect),
// linear triangulation of the pair (Hartley & Zisserman §12.2, inhomogeneous form) and the point
// mapped to the world with the visual-odometry pose of the left camera.
//
// World-fixed distractors. Lamps, glints and other IR sources are dot-like and stereo-consistent,
// so neither the window tests nor the epipolar check tell them from the dot. What does is the
// pose: they stay put in the world while the rig moves, and they were there before the pointer
// was pressed. Every frame, the consistent pairs of dot-like blobs in a region around where the
// trackers look (and the central rectangle) that are not the dot are remembered as world points
// for `fixed_memory_s`; a pair that lands on a remembered point (re-projected with this frame's
// pose, in both cameras) is that distractor and is never taken for the dot — neither when the
// trackers' windows land on it, nor in re-detection, nor to initialise. Initialisation thus
// needs a dot that appears in the central rectangle (the helper's protocol); the dot being
// tracked is never remembered, so a dot held still on a surface (a tap) keeps being tracked.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "client/laser/dot_tracker.h"
#include "common/geometry.h"
#include "common/status.h"

namespace paintbrush::client::laser {

struct StereoLaserOptions {
  DotTrackerOptions tracker;
  // Largest distance (px) of the right dot from the epipolar line of the left one (and back).
  double max_epipolar_px = 1.5;
  // Triangulated depth range (m) in the left camera; outside it the pair is rejected too.
  double min_depth_m = 0.3;
  double max_depth_m = 80.0;
  // World-fixed distractors: remembered for this long after they were last seen; a pair within
  // fixed_match_px (in both cameras) of a remembered one's re-projection is that distractor.
  // 0 s disables the memory (the tracker then takes whatever dot-like pair is nearest).
  double fixed_memory_s = 0.7;
  double fixed_match_px = 2.5;
  // Distractors are watched this far (px) around the regions the trackers search (and around
  // the central rectangle while a tracker is not tracking), so that they are known before the
  // dot's window reaches them. Wider costs time and finds more texture blobs.
  int watch_margin_px = 20;

  Status Validate() const;  // INVALID_ARGUMENT naming the first bad field
};

// A stereo camera pair: intrinsics of each camera and the right camera's pose in the left one.
struct StereoGeometry {
  PinholeCamera left, right;
  Eigen::Isometry3d T_L_R = Eigen::Isometry3d::Identity();

  // A rectified pair with the right camera `baseline_m` along +x of the left one.
  static StereoGeometry Rectified(const PinholeCamera& camera, double baseline_m);
};

// Distance (px) of `right_px` from the epipolar line of `left_px`, averaged with the reverse.
double EpipolarDistancePx(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                          const Eigen::Vector2d& right_px);
// Linear (least-squares, inhomogeneous) triangulation of a pair: the point in the left camera.
Eigen::Vector3d TriangulateLinear(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                                  const Eigen::Vector2d& right_px);

struct LaserMeasurement {
  int64_t stamp_ns = 0;
  DotObservation left, right;
  bool has_point = false;          // a consistent pair was triangulated
  bool epipolar_rejected = false;  // both cameras saw a dot but the pair was rejected
  double epipolar_px = 0;
  Eigen::Vector3d point_C = Eigen::Vector3d::Zero();  // left camera frame
  Eigen::Vector3d point_W = Eigen::Vector3d::Zero();  // T_W_C · point_C
};

// NOT thread safe.
class StereoLaserTracker {
 public:
  // INVALID_ARGUMENT for invalid options or cameras.
  static Result<StereoLaserTracker> Create(const StereoGeometry& geometry,
                                           const StereoLaserOptions& options = {});

  // One IR pair (CV_8UC1 each, the cameras' sizes) with the left camera's pose from VO.
  LaserMeasurement Track(const cv::Mat& ir_left, const cv::Mat& ir_right,
                         const Eigen::Isometry3d& T_W_C, int64_t stamp_ns);
  void Reset();

  const StereoGeometry& geometry() const { return geometry_; }

 private:
  using Candidate = DotTracker::Candidate;

  // One IR pair being tracked and what the stages of Track() share about it.
  struct TrackFrame {
    const cv::Mat& ir_left;
    const cv::Mat& ir_right;
    Eigen::Isometry3d T_W_C, T_C_W;
    int64_t stamp_ns;
    bool memory;                       // the distractor memory is on (fixed_memory_s > 0)
    bool left_idle, right_idle;        // each tracker's state before this frame
    cv::Rect watch_left, watch_right;  // where distractors are watched in each camera
  };
  // The trackers' own dots as a pair.
  struct OwnPair {
    bool both_found = false;  // both trackers report a dot
    bool consistent = false;  // and the pair passes the epipolar and depth checks
    bool is_dot = false;      // and it is no known distractor
    Eigen::Vector3d point_C = Eigen::Vector3d::Zero();
    double epipolar_px = 0;
  };
  // A consistent pair of dot-like blobs, a candidate for the dot.
  struct DotPair {
    Eigen::Vector2d left_px, right_px;
    Eigen::Vector3d point_C;
    double epipolar_px;
    double contrast;
    bool fixed;  // a known world-fixed distractor
    double left_peak, left_contrast, right_peak, right_contrast;
  };

  StereoLaserTracker(const StereoGeometry& geometry, const StereoLaserOptions& options);

  // The stages of Track(), in order, each followed by its helpers.
  TrackFrame BeginFrame(const cv::Mat& ir_left, const cv::Mat& ir_right,
                        const Eigen::Isometry3d& T_W_C, int64_t stamp_ns) const;
  cv::Rect WatchedRegion(const DotTracker& tracker, const cv::Mat& image, bool both_tracking) const;
  void TrackEachCamera(const TrackFrame& f, LaserMeasurement* m, std::vector<Candidate>* left,
                       std::vector<Candidate>* right);
  void ForgetStaleDistractors(int64_t stamp_ns);
  OwnPair CheckOwnPair(const TrackFrame& f, const LaserMeasurement& m) const;
  void AddRedetectionCandidates(const TrackFrame& f, const LaserMeasurement& m,
                                std::vector<Candidate>* left, std::vector<Candidate>* right) const;
  void SearchEpipolarBands(const TrackFrame& f, bool into_right, const std::vector<Candidate>& from,
                           size_t count, std::vector<Candidate>* to) const;
  std::vector<DotPair> ConsistentPairs(const TrackFrame& f, const std::vector<Candidate>& left,
                                       const std::vector<Candidate>& right) const;
  bool DotSized(const Candidate& l, const Candidate& r, const Eigen::Vector3d& point_C) const;
  const DotPair* ChooseRedetected(const TrackFrame& f, const LaserMeasurement& m,
                                  const std::vector<DotPair>& pairs) const;
  void RememberDistractors(const TrackFrame& f, const std::vector<DotPair>& pairs,
                           const DotPair* chosen, bool own_is_dot, const LaserMeasurement& m);
  DotPair RefinePair(const TrackFrame& f, const DotPair& chosen) const;
  void AcceptPair(const DotPair& pair, LaserMeasurement* m);
  void RejectFrame(const TrackFrame& f, const OwnPair& own, LaserMeasurement* m);
  void RememberFrame(const TrackFrame& f, bool has_dot, const Eigen::Vector2d& left_px,
                     const Eigen::Vector2d& right_px);

  // The pair satisfies the epipolar constraint and triangulates within the depth range.
  bool Consistent(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                  Eigen::Vector3d* point_C, double* epipolar_px) const;
  // Where the dot of `px` (left when into_right, else right) can be in the other image.
  cv::Rect EpipolarBand(bool into_right, const Eigen::Vector2d& px) const;
  // A blob of the pair lands on a remembered world-fixed distractor in its camera (T_C_W: this
  // frame's inverse pose); a pair of two distractors, or of the dot and a distractor, is no dot.
  bool OnFixedBlob(bool right, const Eigen::Vector2d& px, const Eigen::Isometry3d& T_C_W) const;
  bool IsFixedDistractor(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                         const Eigen::Isometry3d& T_C_W) const;
  // Both cameras' previous images hold a spot where the world point `point_W` was then (not
  // the dot reported then) about as bright as the pair's blobs now (at left_px, right_px): the
  // blob was there before, fixed in the world.
  bool SeenBefore(const Eigen::Vector3d& point_W, const cv::Mat& ir_left, const cv::Mat& ir_right,
                  const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px) const;

  struct FixedBlob {
    Eigen::Vector3d point_W = Eigen::Vector3d::Zero();
    int64_t last_seen_ns = 0;
  };

  StereoGeometry geometry_;
  StereoLaserOptions options_;
  DotTracker left_, right_;
  std::vector<FixedBlob> fixed_;  // world-fixed dot-like distractors seen recently
  // The previous frame: images (copies of previous_region_), pose and the dot reported then.
  cv::Mat previous_[2];
  cv::Rect previous_region_[2];
  Eigen::Isometry3d previous_T_C_W_ = Eigen::Isometry3d::Identity();
  bool previous_has_dot_ = false;
  Eigen::Vector2d previous_dot_[2] = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
};

}  // namespace paintbrush::client::laser
