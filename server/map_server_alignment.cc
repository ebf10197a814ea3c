// MapServer's relative pose: a pose-only member's keyframes registered on the shared map, the
// verified estimates as its alignment, and its views rendered at the aligned pose, corrected in
// bounded steps.
#include "common/frame_codec.h"
#include "server/map_server.h"
#include "server/relative_pose.h"

namespace paintbrush::server {
namespace {

constexpr int kMaxKeyframePoints = 20000;
constexpr size_t kAlignmentHistory = 32;
// A correction's step between consecutive views, kept under the 2 cm and 0.5 degrees that a
// member would notice as a jump.
constexpr double kStepM = 0.019, kStepDeg = 0.49;

Status Invalid(std::string message) { return {StatusCode::kInvalidArgument, std::move(message)}; }

// The keyframe's points with their grey values; INVALID_ARGUMENT for a malformed list.
Result<std::vector<KeyframePoint>> KeyframePoints(const proto::Keyframe& keyframe) {
  const int n = keyframe.points_c_size();
  if (n == 0 || n % 3 != 0 || n / 3 > kMaxKeyframePoints) {
    return Invalid("keyframe has " + std::to_string(n) + " coordinates; expected 1 to " +
                   std::to_string(kMaxKeyframePoints) + " x y z triples");
  }
  if (keyframe.grey().size() != static_cast<size_t>(n / 3)) {
    return Invalid("keyframe has " + std::to_string(keyframe.grey().size()) + " grey values for " +
                   std::to_string(n / 3) + " points");
  }
  std::vector<KeyframePoint> points(n / 3);
  for (int i = 0; i < n / 3; ++i) {
    points[i].p_C = {keyframe.points_c(3 * i), keyframe.points_c(3 * i + 1),
                     keyframe.points_c(3 * i + 2)};
    if (!points[i].p_C.allFinite()) return Invalid("keyframe has a non-finite point");
    points[i].grey = static_cast<uint8_t>(keyframe.grey()[i]);
  }
  return points;
}

// Two alignment estimates agree when they put the camera of `T_O_C` within 5 cm and 1 degree:
// each registration is good to a few centimetres, so two right ones can differ by more than the
// 3 cm an accepted alignment must hold; a wrong fit (another street, a slide along this one)
// lands decimetres away.
bool AgreeAtCamera(const Eigen::Isometry3d& T_W_O_a, const Eigen::Isometry3d& T_W_O_b,
                   const Eigen::Isometry3d& T_O_C) {
  const Eigen::Isometry3d a = T_W_O_a * T_O_C, b = T_W_O_b * T_O_C;
  return TranslationBetween(a, b) <= 0.05 && DegreesBetween(a, b) <= 1.0;
}

// The alignment halfway between two that agree, at the camera of `T_O_C`: their errors are
// independent, so the mean is nearer the truth than either.
Eigen::Isometry3d Midway(const Eigen::Isometry3d& T_W_O_a, const Eigen::Isometry3d& T_W_O_b,
                         const Eigen::Isometry3d& T_O_C) {
  const Eigen::Isometry3d a = T_W_O_a * T_O_C, b = T_W_O_b * T_O_C;
  Eigen::Isometry3d mid = Eigen::Isometry3d::Identity();
  mid.linear() =
      Eigen::Quaterniond(a.linear()).slerp(0.5, Eigen::Quaterniond(b.linear())).toRotationMatrix();
  mid.translation() = 0.5 * (a.translation() + b.translation());
  return mid * T_O_C.inverse();
}

}  // namespace

MapServer::Alignment* MapServer::AlignmentOfLocked(const ClientKey& who) {
  auto session = sessions_.find(who.session_id);
  if (session == sessions_.end()) return nullptr;
  auto member = session->second.find(who.client_id);
  if (member == session->second.end() || member->second.role != proto::MEMBER_ROLE_POSE_ONLY) {
    return nullptr;
  }
  return &member->second.alignment;
}

Status MapServer::ApplyKeyframeCommand(const ClientKey& who, const proto::Keyframe& keyframe) {
  Result<PinholeCamera> camera = CameraFromProto(keyframe.intrinsics());
  if (!camera.ok()) return camera.status();
  Result<Eigen::Isometry3d> T_O_C = PoseFromProto(keyframe.t_o_c());
  if (!T_O_C.ok()) return T_O_C.status();
  Result<std::vector<KeyframePoint>> points = KeyframePoints(keyframe);
  if (!points.ok()) return points.status();
  Eigen::Isometry3d T_W_O_prior;
  double walked_m = 0;  // since the newest accepted estimate
  {
    std::lock_guard lock(clients_mutex_);
    const Alignment* alignment = AlignmentOfLocked(who);
    if (alignment == nullptr) return Invalid("keyframes are for pose-only members");
    T_W_O_prior = alignment->T_W_O_target;
    if (alignment->p_O_accepted) {
      walked_m = (T_O_C->translation() - *alignment->p_O_accepted).norm();
    }
  }
  // Register on the map's raycast at the pose the current alignment predicts, then verify.
  const Eigen::Isometry3d T_W_C_predicted = T_W_O_prior * *T_O_C;
  map::RenderedView view;
  {
    std::shared_lock lock(map_mutex_);
    view = map_->Raycast(*camera, T_W_C_predicted, raycast_options_);
  }
  Stopwatch watch;
  RegistrationOptions registration;
  registration.map_colour_shaded = true;
  const Registration r = RegisterKeyframe(view.depth_m, view.shaded_bgr, *camera, T_W_C_predicted,
                                          *points, registration);
  const Verdict verdict = VerifyRegistration(r, T_W_C_predicted, BoundsAfterWalking(walked_m));
  timings_.Add("register_keyframe", watch.ElapsedMs());
  const Eigen::Isometry3d T_W_O_estimate = r.T_W_C * T_O_C->inverse();

  proto::AlignmentEstimate entry;
  entry.set_frame_index(keyframe.frame_index());
  entry.set_reason(keyframe.reason());
  entry.set_accepted(verdict.accepted);
  entry.set_verdict(verdict.reason);
  entry.set_inliers(r.inliers);
  entry.set_points(r.points);
  entry.set_rms_m(r.rms_m);
  entry.set_grey_ncc(r.grey_ncc);
  entry.set_correction_m(verdict.correction_m);
  entry.set_correction_deg(verdict.correction_deg);
  *entry.mutable_t_w_o() = PoseToProto(T_W_O_estimate);
  entry.set_uptime_ms(std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::steady_clock::now() - started_)
                          .count());
  std::lock_guard lock(clients_mutex_);
  Alignment* alignment = AlignmentOfLocked(who);
  if (alignment == nullptr) return Invalid("the member left while its keyframe was registered");
  alignment->history.push_back(entry);
  while (alignment->history.size() > kAlignmentHistory) alignment->history.pop_front();
  if (!verdict.accepted) {
    ++alignment->rejected;
    return {StatusCode::kOk, "keyframe " + std::to_string(keyframe.frame_index()) +
                                 ": estimate rejected (" + verdict.reason + ")"};
  }
  // One keyframe can fit the map wrongly (a street is nearly the same along its length): an
  // estimate counts once a second keyframe's agrees with it.
  const bool confirmed =
      alignment->candidate && AgreeAtCamera(*alignment->candidate, T_W_O_estimate, *T_O_C);
  if (!confirmed) {
    alignment->candidate = T_W_O_estimate;
    alignment->history.back().set_accepted(false);
    alignment->history.back().set_verdict(verdict.reason + "; awaiting a second keyframe");
    return {StatusCode::kOk, "keyframe " + std::to_string(keyframe.frame_index()) +
                                 ": estimate verified, awaiting a second keyframe that agrees"};
  }
  alignment->T_W_O_target = Midway(*alignment->candidate, T_W_O_estimate, *T_O_C);
  // The history shows what was accepted: the pair's mean.
  *alignment->history.back().mutable_t_w_o() = PoseToProto(alignment->T_W_O_target);
  alignment->candidate.reset();
  ++alignment->accepted;
  alignment->p_O_accepted = T_O_C->translation();
  return {StatusCode::kOk,
          "keyframe " + std::to_string(keyframe.frame_index()) + ": alignment corrected by " +
              std::to_string(verdict.correction_m * 100) + " cm, " +
              std::to_string(verdict.correction_deg) + " deg (" + verdict.reason + ")"};
}

Eigen::Isometry3d MapServer::MapPoseOfView(const ClientKey& who, const Eigen::Isometry3d& T_O_C) {
  std::lock_guard lock(clients_mutex_);
  Alignment* alignment = AlignmentOfLocked(who);
  if (alignment == nullptr) return T_O_C;
  // The step is bounded where it is seen: at the camera.
  const Eigen::Isometry3d applied = alignment->T_W_O_applied * T_O_C;
  const Eigen::Isometry3d stepped =
      StepTowards(applied, alignment->T_W_O_target * T_O_C, kStepM, kStepDeg);
  alignment->T_W_O_applied = stepped * T_O_C.inverse();
  return stepped;
}

}  // namespace paintbrush::server
