#include "client/laser/stereo_laser_tracker.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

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
  if (!(fixed_memory_s >= 0 && fixed_match_px > 0 && watch_margin_px >= 0)) {
    return Status(StatusCode::kInvalidArgument,
                  "StereoLaserOptions: need fixed_memory_s ≥ 0, fixed_match_px > 0 and "
                  "watch_margin_px ≥ 0");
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
  fixed_.clear();
  previous_[0].release();
  previous_[1].release();
  previous_has_dot_ = false;
}

bool StereoLaserTracker::Consistent(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                                    Eigen::Vector3d* point_C, double* epipolar_px) const {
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
  const Eigen::Vector2d a =
      to.Project(T_to_from * from.Unproject(px.x(), px.y(), options_.min_depth_m));
  const Eigen::Vector2d b =
      to.Project(T_to_from * from.Unproject(px.x(), px.y(), options_.max_depth_m));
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

bool StereoLaserTracker::IsFixedDistractor(const Eigen::Vector2d& left_px,
                                           const Eigen::Vector2d& right_px,
                                           const Eigen::Isometry3d& T_C_W) const {
  return OnFixedBlob(false, left_px, T_C_W) || OnFixedBlob(true, right_px, T_C_W);
}

namespace {

// How far (px) the previous frame is kept around the regions watched in it.
constexpr int kPreviousMarginPx = 40;

// A bright spot's contrast at `px`: the maximum within 2 px less the mean of the ring 5 px out;
// −1 near the border.
double LocalContrast(const cv::Mat& image, const Eigen::Vector2d& px) {
  const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
  constexpr int kInner = 2, kOuter = 5;
  if (u < kOuter || v < kOuter || u >= image.cols - kOuter || v >= image.rows - kOuter) return -1;
  int peak = 0;
  for (int y = v - kInner; y <= v + kInner; ++y) {
    const uchar* row = image.ptr<uchar>(y);
    for (int x = u - kInner; x <= u + kInner; ++x) peak = std::max<int>(peak, row[x]);
  }
  int ring = 0, ring_n = 0;
  for (int y = v - kOuter; y <= v + kOuter; ++y) {
    const uchar* row = image.ptr<uchar>(y);
    const bool edge_row = y == v - kOuter || y == v + kOuter;
    for (int x = u - kOuter; x <= u + kOuter; x += (edge_row ? 1 : 2 * kOuter)) {
      ring += row[x];
      ++ring_n;
    }
  }
  return peak - static_cast<double>(ring) / ring_n;
}

}  // namespace

bool StereoLaserTracker::SeenBefore(const Eigen::Vector3d& point_W, const cv::Mat& ir_left,
                                    const cv::Mat& ir_right, const Eigen::Vector2d& left_px,
                                    const Eigen::Vector2d& right_px) const {
  if (previous_[0].empty()) return false;
  const Eigen::Isometry3d T_X_W[2] = {previous_T_C_W_, geometry_.T_L_R.inverse() * previous_T_C_W_};
  const PinholeCamera* cameras[2] = {&geometry_.left, &geometry_.right};
  const cv::Mat* images[2] = {&ir_left, &ir_right};
  const Eigen::Vector2d* now[2] = {&left_px, &right_px};
  for (int cam = 0; cam < 2; ++cam) {
    const Eigen::Vector3d p = T_X_W[cam] * point_W;
    if (p.z() <= 0) return false;
    const Eigen::Vector2d px = cameras[cam]->Project(p);
    // The dot itself a frame ago (a dot still in the world: a tap) is not a distractor.
    if (previous_has_dot_ && (px - previous_dot_[cam]).norm() < 4.0) return false;
    // As bright a spot then as now (not an edge or texture the dot now lies on).
    const Eigen::Vector2d offset(previous_region_[cam].x, previous_region_[cam].y);
    const double before = LocalContrast(previous_[cam], px - offset);
    const double contrast = LocalContrast(*images[cam], *now[cam]);
    if (before < std::max(0.6 * options_.tracker.min_contrast_grey, 0.5 * contrast)) return false;
  }
  return true;
}

bool StereoLaserTracker::OnFixedBlob(bool right, const Eigen::Vector2d& px,
                                     const Eigen::Isometry3d& T_C_W) const {
  const Eigen::Isometry3d T_X_W = right ? geometry_.T_L_R.inverse() * T_C_W : T_C_W;
  const PinholeCamera& camera = right ? geometry_.right : geometry_.left;
  const double tol2 = options_.fixed_match_px * options_.fixed_match_px;
  for (const FixedBlob& blob : fixed_) {
    const Eigen::Vector3d p = T_X_W * blob.point_W;
    if (p.z() > 0 && (camera.Project(p) - px).squaredNorm() <= tol2) return true;
  }
  return false;
}

LaserMeasurement StereoLaserTracker::Track(const cv::Mat& ir_left, const cv::Mat& ir_right,
                                           const Eigen::Isometry3d& T_W_C, int64_t stamp_ns) {
  const TrackFrame f = BeginFrame(ir_left, ir_right, T_W_C, stamp_ns);
  LaserMeasurement m;
  m.stamp_ns = stamp_ns;
  std::vector<Candidate> left, right;
  TrackEachCamera(f, &m, &left, &right);
  if (f.memory) ForgetStaleDistractors(stamp_ns);

  const OwnPair own = CheckOwnPair(f, m);
  if (own.both_found) m.epipolar_px = own.epipolar_px;
  if (!own.is_dot) AddRedetectionCandidates(f, m, &left, &right);
  const std::vector<DotPair> pairs = ConsistentPairs(f, left, right);
  const DotPair* chosen = own.is_dot ? nullptr : ChooseRedetected(f, m, pairs);
  if (f.memory) RememberDistractors(f, pairs, chosen, own.is_dot, m);

  Eigen::Vector3d point_C = own.point_C;
  if (!own.is_dot) {
    if (chosen == nullptr) {
      RejectFrame(f, own, &m);
      return m;
    }
    const DotPair refined = RefinePair(f, *chosen);
    AcceptPair(refined, &m);
    point_C = refined.point_C;
  }
  RememberFrame(f, true, m.left.pixel, m.right.pixel);
  m.has_point = true;
  m.point_C = point_C;
  m.point_W = T_W_C * m.point_C;
  left_.SetExpectedDepth(m.point_C.z());
  right_.SetExpectedDepth((geometry_.T_L_R.inverse() * m.point_C).z());
  return m;
}

StereoLaserTracker::TrackFrame StereoLaserTracker::BeginFrame(const cv::Mat& ir_left,
                                                              const cv::Mat& ir_right,
                                                              const Eigen::Isometry3d& T_W_C,
                                                              int64_t stamp_ns) const {
  const bool both_tracking =
      left_.state() == DotState::kTracking && right_.state() == DotState::kTracking;
  return {ir_left,
          ir_right,
          T_W_C,
          T_W_C.inverse(),
          stamp_ns,
          options_.fixed_memory_s > 0,
          left_.state() == DotState::kIdle,
          right_.state() == DotState::kIdle,
          WatchedRegion(left_, ir_left, both_tracking),
          WatchedRegion(right_, ir_right, both_tracking)};
}

cv::Rect StereoLaserTracker::WatchedRegion(const DotTracker& tracker, const cv::Mat& image,
                                           bool both_tracking) const {
  // Around where the tracker looks now and, unless both track the dot, the central rectangle
  // (so that distractors are known when the trackers fall back to it).
  const int g = options_.watch_margin_px;
  cv::Rect region = tracker.WatchRegion(image, g);
  if (!both_tracking) {
    const cv::Rect c = tracker.CentralRect(image);
    region |= cv::Rect(c.x - g, c.y - g, c.width + 2 * g, c.height + 2 * g) &
              cv::Rect(0, 0, image.cols, image.rows);
  }
  return region;
}

void StereoLaserTracker::TrackEachCamera(const TrackFrame& f, LaserMeasurement* m,
                                         std::vector<Candidate>* left,
                                         std::vector<Candidate>* right) {
  // Dot-like blobs of both cameras in the watched regions: the distractors to remember, the
  // dot's candidates when the trackers' own pair is not the dot, and, for an idle tracker, its
  // search of the central rectangle (inside the watched region).
  if (f.memory) {
    *left = left_.CandidatesIn(f.ir_left, f.watch_left, /*precise=*/false, options_.min_depth_m);
    *right =
        right_.CandidatesIn(f.ir_right, f.watch_right, /*precise=*/false, options_.min_depth_m);
  }
  m->left = left_.Track(f.ir_left, f.stamp_ns, f.memory && f.left_idle ? left : nullptr);
  m->right = right_.Track(f.ir_right, f.stamp_ns, f.memory && f.right_idle ? right : nullptr);
}

void StereoLaserTracker::ForgetStaleDistractors(int64_t stamp_ns) {
  const int64_t keep_ns = static_cast<int64_t>(options_.fixed_memory_s * 1e9);
  std::erase_if(fixed_, [&](const FixedBlob& b) { return stamp_ns - b.last_seen_ns > keep_ns; });
}

StereoLaserTracker::OwnPair StereoLaserTracker::CheckOwnPair(const TrackFrame& f,
                                                             const LaserMeasurement& m) const {
  OwnPair own;
  own.both_found = m.left.found && m.right.found;
  own.consistent =
      own.both_found && Consistent(m.left.pixel, m.right.pixel, &own.point_C, &own.epipolar_px);
  own.is_dot = own.consistent;
  if (own.is_dot && f.memory &&
      (IsFixedDistractor(m.left.pixel, m.right.pixel, f.T_C_W) ||
       SeenBefore(f.T_W_C * own.point_C, f.ir_left, f.ir_right, m.left.pixel, m.right.pixel))) {
    own.is_dot = false;  // the windows landed on a known distractor
  }
  return own;
}

void StereoLaserTracker::AddRedetectionCandidates(const TrackFrame& f, const LaserMeasurement& m,
                                                  std::vector<Candidate>* left,
                                                  std::vector<Candidate>* right) const {
  // Without the memory, the candidates are looked for only when the trackers' pair is no dot.
  if (!f.memory) {
    *left = left_.Candidates(f.ir_left);
    *right = right_.Candidates(f.ir_right);
  }
  if (m.left.found) left->push_back({m.left.pixel, m.left.peak_grey, 0, m.left.area_px});
  if (m.right.found) right->push_back({m.right.pixel, m.right.peak_grey, 0, m.right.area_px});
  // Along the epipolar bands of the other camera's strongest blobs (the dot may have jumped
  // in depth, far from one tracker's prediction).
  const size_t left_own = left->size(), right_own = right->size();
  SearchEpipolarBands(f, /*into_right=*/true, *left, left_own, right);
  SearchEpipolarBands(f, /*into_right=*/false, *right, right_own, left);
}

void StereoLaserTracker::SearchEpipolarBands(const TrackFrame& f, bool into_right,
                                             const std::vector<Candidate>& from, size_t count,
                                             std::vector<Candidate>* to) const {
  // Blobs on a remembered distractor are no dot whatever they pair with: their bands are not
  // searched (static lamps and glints would otherwise cost a band search each, every frame).
  const DotTracker& tracker = into_right ? right_ : left_;
  const cv::Mat& image = into_right ? f.ir_right : f.ir_left;
  for (size_t i = 0, searched = 0; i < count && searched < 4; ++i) {
    if (f.memory && OnFixedBlob(!into_right, from[i].pixel, f.T_C_W)) continue;
    ++searched;
    for (const Candidate& c : tracker.CandidatesIn(image, EpipolarBand(into_right, from[i].pixel),
                                                   /*precise=*/true, options_.min_depth_m)) {
      to->push_back(c);
    }
  }
}

std::vector<StereoLaserTracker::DotPair> StereoLaserTracker::ConsistentPairs(
    const TrackFrame& f, const std::vector<Candidate>& left,
    const std::vector<Candidate>& right) const {
  std::vector<DotPair> pairs;
  for (const Candidate& l : left) {
    for (const Candidate& r : right) {
      DotPair pair{l.pixel,
                   r.pixel,
                   Eigen::Vector3d::Zero(),
                   0,
                   l.contrast + r.contrast,
                   false,
                   l.peak,
                   l.contrast,
                   r.peak,
                   r.contrast};
      if (!Consistent(l.pixel, r.pixel, &pair.point_C, &pair.epipolar_px)) continue;
      if (!DotSized(l, r, pair.point_C)) continue;
      bool duplicate = false;  // the same blobs found by two searches
      for (const DotPair& q : pairs) {
        duplicate = duplicate ||
                    ((q.left_px - l.pixel).norm() < 0.5 && (q.right_px - r.pixel).norm() < 0.5);
      }
      if (duplicate) continue;
      pair.fixed =
          f.memory && (IsFixedDistractor(l.pixel, r.pixel, f.T_C_W) ||
                       SeenBefore(f.T_W_C * pair.point_C, f.ir_left, f.ir_right, l.pixel, r.pixel));
      pairs.push_back(pair);
    }
  }
  return pairs;
}

bool StereoLaserTracker::DotSized(const Candidate& l, const Candidate& r,
                                  const Eigen::Vector3d& point_C) const {
  // Blobs far smaller than a dot at the pair's depth: two different blobs paired; far larger: a
  // lamp or a sunlit patch, not the dot.
  const double right_depth = (geometry_.T_L_R.inverse() * point_C).z();
  return !((l.area > 0 && l.area < left_.MinDotArea(point_C.z(), l.contrast)) ||
           (r.area > 0 && r.area < right_.MinDotArea(right_depth, r.contrast)) ||
           l.area > left_.MaxDotArea(point_C.z()) || r.area > right_.MaxDotArea(right_depth));
}

const StereoLaserTracker::DotPair* StereoLaserTracker::ChooseRedetected(
    const TrackFrame& f, const LaserMeasurement& m, const std::vector<DotPair>& pairs) const {
  // Joint re-detection: the consistent pair that is no known distractor, nearest the trackers'
  // predictions; with both trackers idle, one in the central rectangle, nearest its centre
  // (where the helper starts a stroke).
  const cv::Rect central = left_.CentralRect(f.ir_left);
  const Eigen::Vector2d centre(central.x + 0.5 * central.width, central.y + 0.5 * central.height);
  // Gates: 3 σ of each tracker's prediction (its motion model), within the re-detection limits.
  const auto gate_of = [&](const DotTracker& t) {
    return std::clamp(3.0 * t.PredictionSigmaPx(), 1.0 * options_.tracker.max_window_radius_px,
                      static_cast<double>(options_.tracker.max_redetect_radius_px));
  };
  const double left_gate = gate_of(left_), right_gate = gate_of(right_);
  const DotPair* chosen = nullptr;
  double best_cost = std::numeric_limits<double>::infinity();
  for (const DotPair& pair : pairs) {
    if (pair.fixed) continue;
    double cost = -1e-3 * pair.contrast;  // ties: the brighter pair
    if (f.left_idle && f.right_idle) {
      if (!central.contains(
              cv::Point(static_cast<int>(pair.left_px.x()), static_cast<int>(pair.left_px.y())))) {
        continue;
      }
      cost += (pair.left_px - centre).norm();
    }
    if (!f.left_idle) {
      const double d = (pair.left_px - m.left.predicted).norm();
      if (d > left_gate) continue;
      cost += d;
    }
    if (!f.right_idle) {
      const double d = (pair.right_px - m.right.predicted).norm();
      if (d > right_gate) continue;
      cost += d;
    }
    if (cost < best_cost) {
      best_cost = cost;
      chosen = &pair;
    }
  }
  return chosen;
}

void StereoLaserTracker::RememberDistractors(const TrackFrame& f, const std::vector<DotPair>& pairs,
                                             const DotPair* chosen, bool own_is_dot,
                                             const LaserMeasurement& m) {
  // The pairs that are not the dot, as world-fixed distractors.
  const Eigen::Vector2d dot_left = chosen ? chosen->left_px : m.left.pixel;
  const Eigen::Vector2d dot_right = chosen ? chosen->right_px : m.right.pixel;
  const bool has_dot = chosen != nullptr || own_is_dot;
  const Eigen::Isometry3d T_R_W = geometry_.T_L_R.inverse() * f.T_C_W;
  const double tol2 = options_.fixed_match_px * options_.fixed_match_px;
  for (const DotPair& pair : pairs) {
    if (has_dot &&
        ((pair.left_px - dot_left).norm() < 3.0 || (pair.right_px - dot_right).norm() < 3.0)) {
      continue;  // the dot, or a pairing with it
    }
    const Eigen::Vector3d point_W = f.T_W_C * pair.point_C;
    FixedBlob* same = nullptr;
    for (FixedBlob& blob : fixed_) {
      const Eigen::Vector3d p_L = f.T_C_W * blob.point_W, p_R = T_R_W * blob.point_W;
      if (p_L.z() > 0 && p_R.z() > 0 &&
          (geometry_.left.Project(p_L) - pair.left_px).squaredNorm() <= tol2 &&
          (geometry_.right.Project(p_R) - pair.right_px).squaredNorm() <= tol2) {
        same = &blob;
        break;
      }
    }
    if (same == nullptr) {
      fixed_.push_back({});
      same = &fixed_.back();
    }
    same->point_W = point_W;  // glints slide as the view changes: follow the latest sighting
    same->last_seen_ns = f.stamp_ns;
  }
}

void StereoLaserTracker::RememberFrame(const TrackFrame& f, bool has_dot,
                                       const Eigen::Vector2d& left_px,
                                       const Eigen::Vector2d& right_px) {
  // The frame, for SeenBefore() in the next one.
  if (!f.memory) return;
  // Only around where the next frame's candidates can come from (this frame's watched region
  // and the central rectangle's, grown by the rig's motion in a frame): a spot projected
  // outside that has no previous-frame evidence, as at the image border.
  const cv::Rect* watched[2] = {&f.watch_left, &f.watch_right};
  const cv::Mat* images[2] = {&f.ir_left, &f.ir_right};
  const DotTracker* trackers[2] = {&left_, &right_};
  for (int cam = 0; cam < 2; ++cam) {
    const cv::Mat& image = *images[cam];
    const int g = options_.watch_margin_px + kPreviousMarginPx;
    const cv::Rect c = trackers[cam]->CentralRect(image);
    const cv::Rect w = *watched[cam] | c;
    previous_region_[cam] = cv::Rect(w.x - g, w.y - g, w.width + 2 * g, w.height + 2 * g) &
                            cv::Rect(0, 0, image.cols, image.rows);
    image(previous_region_[cam]).copyTo(previous_[cam]);
  }
  previous_T_C_W_ = f.T_C_W;
  previous_has_dot_ = has_dot;
  previous_dot_[0] = left_px;
  previous_dot_[1] = right_px;
}

StereoLaserTracker::DotPair StereoLaserTracker::RefinePair(const TrackFrame& f,
                                                           const DotPair& chosen) const {
  // The chosen pair's centres from the Gaussian fit (the search used quick centroids).
  DotPair refined = chosen;
  if (!f.memory) return refined;
  // (contrast 0: a tracker's own dot, already fitted)
  if (chosen.left_contrast > 0) {
    refined.left_px =
        left_.RefinedCentre(f.ir_left, {chosen.left_px, chosen.left_peak, chosen.left_contrast, 0});
  }
  if (chosen.right_contrast > 0) {
    refined.right_px = right_.RefinedCentre(
        f.ir_right, {chosen.right_px, chosen.right_peak, chosen.right_contrast, 0});
  }
  if (!Consistent(refined.left_px, refined.right_px, &refined.point_C, &refined.epipolar_px)) {
    refined = chosen;
  }
  return refined;
}

void StereoLaserTracker::AcceptPair(const DotPair& pair, LaserMeasurement* m) {
  left_.Accept(pair.left_px);
  right_.Accept(pair.right_px);
  m->left.found = m->right.found = true;
  m->left.redetected = m->right.redetected = true;
  m->left.pixel = pair.left_px;
  m->right.pixel = pair.right_px;
  m->left.state = m->right.state = DotState::kTracking;
  m->epipolar_px = pair.epipolar_px;
}

void StereoLaserTracker::RejectFrame(const TrackFrame& f, const OwnPair& own, LaserMeasurement* m) {
  // No dot in this frame: both trackers re-detect (or stay idle).
  RememberFrame(f, false, Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero());
  m->epipolar_rejected = own.both_found && !own.consistent;
  left_.Reject();
  right_.Reject();
  m->left.state = left_.state();
  m->right.state = right_.state();
}

}  // namespace paintbrush::client::laser
