// The laser dot tracker of one IR camera (Semantic Paintbrush, "The laser paintbrush"): the
// helper initialises it by pointing into a central rectangle; from then on a constant-velocity
// Kalman filter predicts a local window in the next frame, the window is thresholded, and the
// tracker switches to re-detection when the window's mean intensity exceeds a fraction alpha of
// its maximum (a bright area, not a dot), the thresholded pixels are not one connected blob (a
// distractor shares the window), or the blob is much larger than a dot at the expected distance.
// Re-detection looks for a dot-like blob in a region around the last position that grows while
// the dot stays missing; after `max_redetect_frames` it gives up and waits for the central
// rectangle again. Dot centres are refined by a least-squares Gaussian fit (saturated pixels
// left out): sub-pixel centres are what triangulation at street distances needs.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "common/status.h"

namespace paintbrush::client::laser {

struct DotTrackerOptions {
  // Central initialisation rectangle: this fraction of the image width and height.
  double init_rect_fraction = 0.3;
  // Half size (px) of the tracking window, grown by 2.5 σ of the predicted position, at most
  // max_window_radius_px.
  int window_radius_px = 10;
  int max_window_radius_px = 48;
  // Re-detection region: half size around the last position, growing per missed frame. The
  // stereo layer accepts a re-detected dot within 3 σ of the prediction, at least
  // max_window_radius_px and at most max_redetect_radius_px away.
  int redetect_radius_px = 40;
  int redetect_growth_px = 20;
  int max_redetect_radius_px = 80;
  // Frames of re-detection without a dot before the tracker waits for the central rectangle:
  // 0.4 s at 15 Hz, long enough for a sweep across the sky or a gap between facades; longer
  // searches mostly find distractors once the pointer is off.
  int max_redetect_frames = 6;
  // A dot's peak must be this many grey levels above the window's mean. A dot stands well above
  // its surroundings at any range of the rig's optics; the default sits just above facade texture
  // and noise, keeping them out of the candidates.
  double min_contrast_grey = 50.0;
  // Re-detection when the window's mean exceeds alpha × its maximum.
  double alpha = 0.75;
  // Pixels above mean + threshold_fraction · (max − mean) form the blob.
  double threshold_fraction = 0.5;
  // Expected dot: σ = max(dot_sigma_min_px, dot_sigma_1m_px / z) at distance z (the rig's optics);
  // a blob with more than max_blob_factor × the expected area (+ 6 px) is not a dot.
  double dot_sigma_1m_px = 4.0;
  double dot_sigma_min_px = 0.8;
  double max_blob_factor = 4.0;
  // Profile: the optics blur every dot to σ ≥ dot_sigma_min_px, so along each image axis the two
  // neighbours of its brightest pixel hold together at least 2·exp(−1 / (2σ²)) ≈ 0.9 of that
  // pixel's excess over the local background (more when the dot is off-centre or saturated).
  // A blob below min_profile_ratio along either axis is sharper than the optics allow: a
  // one-pixel glint, or a streak one pixel wide (edges of poles and window frames in the sun).
  double min_profile_ratio = 0.45;
  // Edges: a dot is a blurred spot whose brightness falls off gradually. From a blob's area
  // above the threshold and its contrast follows the σ of the Gaussian it would be,
  // and the excess that Gaussian keeps just outside the lit pixels. A blob of ≥ 12 px whose
  // surrounding pixels hold less than min_edge_ratio of that expected excess (when it is at
  // least min_edge_excess_grey, clear of noise) ends abruptly: a lit patch (a car's window, a
  // sunlit wall), not the dot.
  // A saturated blob's contrast is unknown: the test assumes the brightest the dot can be,
  // max_dot_grey on the sensor's 8-bit scale (the pointer's power at its nearest range, above
  // what the sensor can show), which expects the least edge.
  double min_edge_ratio = 0.4;
  double min_edge_excess_grey = 15.0;
  double max_dot_grey = 1000.0;
  // Kalman filter: acceleration noise (px/s²) and measurement noise (px). A held pointer that
  // starts a sweep reaches its full speed within one frame.
  double accel_noise_px_s2 = 8000.0;
  double measurement_noise_px = 0.5;

  Status Validate() const;  // INVALID_ARGUMENT naming the first bad field
};

enum class DotState {
  kIdle,         // not initialised: waiting for the dot in the central rectangle
  kTracking,     // the dot was found in the predicted window (or just re-detected)
  kRedetecting,  // the dot was not found; searching near the last position
};

struct DotObservation {
  bool found = false;                // a dot is reported in this frame
  bool redetected = false;           // found by (re-)detection rather than in the tracking window
  DotState state = DotState::kIdle;  // state after this frame
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // sub-pixel centre, pixel-centre convention
  double peak_grey = 0;
  int area_px = 0;
  Eigen::Vector2d predicted = Eigen::Vector2d::Zero();  // Kalman prediction for this frame
};

// NOT thread safe; one per camera.
class DotTracker {
 public:
  // `options` must be valid (Validate()).
  explicit DotTracker(const DotTrackerOptions& options = {});

  // A dot-like blob (for the stereo layer's joint re-detection).
  struct Candidate {
    Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
    double peak = 0, contrast = 0;
    int area = 0;
  };

  // One IR frame (CV_8UC1) at a stamp after the previous one. An idle tracker looks for the dot
  // in the central rectangle; `idle_candidates`, if given, are this frame's CandidatesIn() of a
  // region that contains the rectangle (the stereo layer's distractor watch) and stand in for
  // that search, so that the rectangle is scanned once per frame, not twice.
  DotObservation Track(const cv::Mat& ir, int64_t stamp_ns,
                       const std::vector<Candidate>* idle_candidates = nullptr);
  // The stereo check failed: drop this frame's dot and re-detect from the next frame on.
  void ForceRedetect();

  // Dot-like blobs of this frame where the tracker would look for the dot: the central rectangle
  // when idle, else around the last position (growing while missed) and the prediction. Call
  // after Track() on the same image.
  std::vector<Candidate> Candidates(const cv::Mat& ir) const;
  // Dot-like blobs in `roi` (clipped to the image), strongest first. Centres from the Gaussian
  // fit when `precise`, else from a 3×3 centroid (coarser; cheap for many blobs at once).
  // Blobs up to the size of a dot at `nearest_depth_m` (> 0), else at the expected depth: the
  // stereo layer, which checks each pair's blobs against its triangulated depth, passes its
  // nearest depth, so that a dot that jumps nearer (onto a tree in front of a facade) is found.
  std::vector<Candidate> CandidatesIn(const cv::Mat& ir, const cv::Rect& roi, bool precise = true,
                                      double nearest_depth_m = 0) const;
  // The Gaussian-fit centre of a candidate found with precise = false.
  Eigen::Vector2d RefinedCentre(const cv::Mat& ir, const Candidate& candidate) const {
    return RefineCentre(ir, candidate.pixel, candidate.peak - candidate.contrast);
  }
  // Where Candidates() looks, grown by `margin_px` on every side and clipped to the image (the
  // stereo layer watches this region for world-fixed distractors before they come closer).
  cv::Rect WatchRegion(const cv::Mat& ir, int margin_px) const;
  // The central initialisation rectangle of an image of this size.
  cv::Rect CentralRect(const cv::Mat& ir) const;
  // The stereo layer chose `pixel` as this frame's dot (replaces what Track() found: the filter
  // is corrected from this frame's prediction).
  void Accept(const Eigen::Vector2d& pixel);
  // The stereo layer found no consistent dot in this frame (replaces what Track() found): an
  // idle tracker stays idle, else re-detection with a growing region, idle after
  // max_redetect_frames missed frames.
  void Reject();
  // Standard deviation (px) of this frame's prediction, before its measurement (after Track()).
  double PredictionSigmaPx() const { return std::sqrt(std::max(saved_P_(0, 0), saved_P_(1, 1))); }
  // The largest area (px above the detection threshold) of a dot at the expected depth, and the
  // smallest a dot of `contrast` grey levels at depth_m can have (a far blob cannot be a near
  // dot: pairs of two different blobs triangulate near).
  int MinDotArea(double depth_m, double contrast) const;
  // The largest area (px above the detection threshold) of a dot at depth_m (the tracker's own
  // size test, at the expected depth).
  int MaxDotArea(double depth_m) const;
  // The current prediction (after Track()) or the last position.
  Eigen::Vector2d Prediction() const { return x_.head<2>(); }
  // Distance of the dot (m) from triangulation, for the expected dot size.
  void SetExpectedDepth(double depth_m) { expected_depth_m_ = depth_m; }
  void Reset();

  DotState state() const { return state_; }
  const DotTrackerOptions& options() const { return options_; }

 private:
  using Blob = Candidate;
  // A dot found in the tracking window: its brightest pixel (image coordinates), that pixel's
  // value, the window's mean and the blob's area.
  struct WindowDot {
    cv::Point peak;
    double max_value = 0, mean = 0;
    int area = 0;
  };
  DotObservation TrackImpl(const cv::Mat& ir, int64_t stamp_ns,
                           const std::vector<Candidate>* idle_candidates);
  // The stages of TrackImpl(), one per state: an idle tracker looks in the central rectangle, a
  // tracking one in the predicted window, and either re-detects near the last position when that
  // fails.
  DotObservation DetectInCentre(const cv::Mat& ir, const std::vector<Candidate>* idle_candidates);
  std::optional<Blob> DotInCentre(const cv::Mat& ir,
                                  const std::vector<Candidate>* idle_candidates) const;
  std::optional<DotObservation> TrackInWindow(const cv::Mat& ir, const Eigen::Vector2d& predicted);
  // The window holds one round, dot-sized blob with a dot's profile and edges; the switches to
  // re-detection are no dot, a bright area, several blobs and too big a blob.
  std::optional<WindowDot> DotInWindow(const cv::Mat& ir, const cv::Rect& window) const;
  DotObservation Redetect(const cv::Mat& ir, const Eigen::Vector2d& predicted);
  // The tracker follows `dot`, found by (re-)detection; the observation reports it.
  DotObservation FoundByDetection(const Blob& dot);
  cv::Rect SearchRegion(const cv::Mat& ir) const;
  // The optics' blur of a dot at depth_m: σ = max(dot_sigma_min_px, dot_sigma_1m_px / z).
  double SigmaAt(double depth_m) const;
  double ExpectedSigma() const;
  int MaxBlobArea() const;
  // The profile test (min_profile_ratio) at the brightest pixel `peak` of a blob on background
  // level `background`.
  bool DotProfile(const cv::Mat& ir, const cv::Point& peak, double background) const;
  // Dot-like blobs in `roi` (clipped), strongest contrast first.
  std::vector<Blob> FindDots(const cv::Mat& ir, cv::Rect roi, bool precise, int max_area) const;
  // Sub-pixel centre: Gaussian fit around the brightest pixel near `start`.
  Eigen::Vector2d RefineCentre(const cv::Mat& ir, const Eigen::Vector2d& start, double bg) const;
  void Predict(double dt_s);
  void Correct(const Eigen::Vector2d& z);
  void Initialise(const Eigen::Vector2d& z);

  const DotTrackerOptions options_;
  DotState state_ = DotState::kIdle;
  Eigen::Vector4d x_ = Eigen::Vector4d::Zero();  // u, v, du/dt, dv/dt
  Eigen::Matrix4d P_ = Eigen::Matrix4d::Identity();
  Eigen::Vector2d last_pixel_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d track_pixel_ = Eigen::Vector2d::Zero();  // what Track() reported, if found
  bool track_found_ = false;
  int64_t last_stamp_ns_ = 0;
  bool has_stamp_ = false;
  int missed_ = 0;
  double expected_depth_m_ = 3.0;
  // The state before this frame's measurement (after the prediction), so that Accept() and
  // Reject() replace what Track() did rather than add to it.
  DotState saved_state_ = DotState::kIdle;
  Eigen::Vector4d saved_x_ = Eigen::Vector4d::Zero();
  Eigen::Matrix4d saved_P_ = Eigen::Matrix4d::Identity();
  Eigen::Vector2d saved_last_pixel_ = Eigen::Vector2d::Zero();
  int saved_missed_ = 0;
};

}  // namespace paintbrush::client::laser
