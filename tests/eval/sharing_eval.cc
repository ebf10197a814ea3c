// Eval suite "sharing": the relative pose of a pose-only user in a shared session, on the
// simulated street (320x240, f = 250 px). The helper (mapper) fuses the street's exact frames,
// kAheadFrames ahead of the user; the user runs her own glasses pipeline (stereo, VO) on the rig
// frames, her odometry carrying an injected drift of a known rate on top of VO's own, and sends a
// keyframe pair when she starts and every kKeyframeEvery frames; her views are requested at her
// odometry poses, every frame, from an in-process MapServer.
//  * rel_pose_err_cm / _deg (median, max): the accepted alignment at the keyframe's camera against
//    the true pose, right after each accepted re-estimation.
//  * rel_pose_accepted / _rejected: estimates counted / not (rejected or unconfirmed).
//  * view_jump_cm_max / _deg_max: the largest change between consecutive views that the alignment
//    made (the user's own motion taken out).
//  * user_view_within_8cm_percent: of the pixels with true depth in (0.3, 15) m, the share whose
//    view depth is within 8 cm of the simulator's at her true pose (every 5th view).
//  * rel_pose_false_accepted: keyframe pairs from another street (seed + 100) that were counted.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/glasses_pipeline.h"
#include "client/sim/street_simulator.h"
#include "client/sources/source_registry.h"
#include "common/frame_codec.h"
#include "server/map_server.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

constexpr int kFrames = 300;
constexpr int kAheadFrames = 40;  // the helper is about 4 m ahead
constexpr int kKeyframeEvery = 60;
constexpr int kConfirmAfter = 5;
// Injected drift per frame: 2 mm along x, 1 mm along z, 0.01 degrees about the vertical.
constexpr double kDriftXPerFrame = 0.002, kDriftZPerFrame = 0.001, kDriftDegPerFrame = 0.01;

Eigen::Isometry3d Drift(int frame) {
  Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
  d.linear() = Eigen::AngleAxisd(kDriftDegPerFrame * frame * M_PI / 180, Eigen::Vector3d::UnitY())
                   .toRotationMatrix();
  d.translation() = Eigen::Vector3d(kDriftXPerFrame * frame, 0, kDriftZPerFrame * frame);
  return d;
}

double Cm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return 100.0 * (a.translation() - b.translation()).norm();
}
double Deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180.0 / M_PI;
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
double Max(const std::vector<double>& v) {
  return v.empty() ? NAN : *std::max_element(v.begin(), v.end());
}

// The figures of one walk: alignment errors, view jumps, view fidelity, estimates counted.
struct SharingRun {
  std::vector<double> err_cm, err_deg;  // right after each accepted estimate
  double jump_cm = 0, jump_deg = 0;
  uint64_t within = 0, compared = 0;
  uint64_t accepted = 0, rejected = 0;
};

const server::ClientKey kHelper{"street", "helper"}, kUser{"street", "user"};

// The newest alignment estimate of the user, from the server's statistics.
Result<Eigen::Isometry3d> NewestEstimate(const server::MapServer& server) {
  const proto::ServerStats stats = server.Stats();
  for (const proto::MemberInfo& m : stats.members()) {
    if (m.client_id() == kUser.client_id && m.alignment_history_size() > 0) {
      return PoseFromProto(m.alignment_history(m.alignment_history_size() - 1).t_w_o());
    }
  }
  return Status(StatusCode::kNotFound, "no alignment estimate");
}

// Sends the keyframe due at `frame` (a pair: one, then a second kConfirmAfter frames later);
// counts the outcome and, when accepted, the error of the estimate at the keyframe's camera.
Status SendKeyframeIfDue(server::MapServer& server, int frame, const RgbdFrame& odometry_frame,
                         const Eigen::Isometry3d& T_W_C_true, SharingRun* run) {
  const int phase = frame % kKeyframeEvery;
  if (phase != 0 && phase != kConfirmAfter) return Status::Ok();
  const Status s = server.ApplyCommand(
      kUser, client::KeyframeCommand(odometry_frame, frame, phase == 0 ? "periodic" : "confirm"));
  if (!s.ok()) return s;
  // How far this estimate (accepted or not) is from the truth: whether its verdict was right.
  if (Result<Eigen::Isometry3d> T_W_O = NewestEstimate(server); T_W_O.ok()) {
    const Eigen::Isometry3d estimate = *T_W_O * odometry_frame.T_W_C;
    Progress(
        "sharing: frame %d, estimate %.1f cm, %.2f deg from the truth (odometry %.1f cm, "
        "%.2f deg): %s\n",
        frame, Cm(estimate, T_W_C_true), Deg(estimate, T_W_C_true),
        Cm(odometry_frame.T_W_C, T_W_C_true), Deg(odometry_frame.T_W_C, T_W_C_true),
        s.message().c_str());
  }
  if (s.message().find("corrected") == std::string::npos) {
    run->rejected += phase == kConfirmAfter;  // a pair that did not count
    return Status::Ok();
  }
  ++run->accepted;
  Result<Eigen::Isometry3d> T_W_O = NewestEstimate(server);
  if (!T_W_O.ok()) return T_W_O.status();
  const Eigen::Isometry3d estimate = *T_W_O * odometry_frame.T_W_C;
  run->err_cm.push_back(Cm(estimate, T_W_C_true));
  run->err_deg.push_back(Deg(estimate, T_W_C_true));
  return Status::Ok();
}

// The share of the view's pixels with true depth in (0.3, 15) m within 8 cm of the truth.
void CompareView(const proto::RaycastView& view, const cv::Mat& truth_depth, SharingRun* run) {
  Result<ViewImages> images = DecodeViewImages(view);
  if (!images.ok()) return;
  for (int v = 0; v < truth_depth.rows; ++v) {
    for (int u = 0; u < truth_depth.cols; ++u) {
      const float z = truth_depth.at<float>(v, u);
      if (!(z > 0.3f && z < 15.0f)) continue;
      ++run->compared;
      const float got = images->depth_m.at<float>(v, u);
      run->within += got > 0 && std::abs(got - z) <= 0.08f;
    }
  }
}

// The street at quarter size (320x240, f = 250 px), as the user's glasses stream it here.
client::sim::StreetSimOptions QuarterStreet(uint32_t seed) {
  client::sim::StreetSimOptions o;
  o.seed = seed;
  o.rig.width = 320;
  o.rig.height = 240;
  o.rig.focal_px = 250;
  return o;
}

// A server without frame rate limits, with the helper as mapper and the user as pose-only member.
Result<std::unique_ptr<server::MapServer>> SharedSession() {
  proto::ServerOptions options = server::DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  auto server = std::make_unique<server::MapServer>(options);
  proto::Membership join;
  join.set_role(proto::MEMBER_ROLE_MAPPER);
  if (Status s = server->ApplyMembership(kHelper, join); !s.ok()) return s;
  join.set_role(proto::MEMBER_ROLE_POSE_ONLY);
  if (Status s = server->ApplyMembership(kUser, join); !s.ok()) return s;
  return server;
}

Result<SharingRun> Walk(int seed) {
  auto sim = client::sim::StreetSimulator::Create(QuarterStreet(seed));
  if (!sim.ok()) return sim.status();
  proto::SourceOptions source_options;
  source_options.set_kind("street");
  source_options.set_width(320);
  source_options.set_height(240);
  source_options.set_focal_px(250);
  source_options.set_seed(seed);
  source_options.set_depth("truth");
  auto source = client::sources::CreateFrameSource(source_options, /*stereo_pairs=*/true);
  if (!source.ok()) return source.status();
  auto pipeline = client::GlassesPipeline::Create((*source)->camera(), (*source)->baseline_m());
  if (!pipeline.ok()) return pipeline.status();

  auto session = SharedSession();
  if (!session.ok()) return session.status();
  server::MapServer& server = **session;

  SharingRun run;
  int fused = 0;
  std::optional<Eigen::Isometry3d> previous_view, previous_odometry;
  for (int i = 0; i < kFrames && (*source)->HasNext(); ++i) {
    for (; fused <= i + kAheadFrames; fused += 2) {  // the helper, ahead
      const FrameReply r =
          server.SubmitFrame(kHelper, FrameToProto((*sim)->LeftRgbd(fused), FrameEncoding{}));
      if (!r.status.ok()) return r.status;
    }
    Result<client::sources::Frame> frame = (*source)->Next();
    if (!frame.ok()) return frame.status();
    Result<client::GlassesOutput> out = (*pipeline)->Process(*frame);
    if (!out.ok()) return out.status();
    if (out->vo.lost || !frame->T_W_C_truth) continue;
    RgbdFrame odometry = out->frame;
    odometry.T_W_C = Drift(i) * out->frame.T_W_C;  // her odometry, drifting
    if (Status s = SendKeyframeIfDue(server, i, odometry, *frame->T_W_C_truth, &run); !s.ok())
      return s;
    proto::ViewRequest request;
    request.set_request_id(i);
    request.set_encoding(proto::IMAGE_RAW);
    *request.mutable_intrinsics() = CameraToProto(odometry.camera);
    *request.mutable_t_w_c() = PoseToProto(odometry.T_W_C);
    Result<proto::RaycastView> view = server.RenderView(kUser, request);
    if (!view.ok()) return view.status();
    const Eigen::Isometry3d at = PoseFromProto(view->t_w_c()).value();
    if (previous_view) {
      // Where the previous alignment would have put this view: the difference is the jump.
      const Eigen::Isometry3d unchanged =
          *previous_view * previous_odometry->inverse() * odometry.T_W_C;
      run.jump_cm = std::max(run.jump_cm, Cm(unchanged, at));
      run.jump_deg = std::max(run.jump_deg, Deg(unchanged, at));
    }
    previous_view = at;
    previous_odometry = odometry.T_W_C;
    if (i % 5 == 0) CompareView(*view, (*sim)->LeftRgbd(i).depth_m, &run);
  }
  return run;
}

// Keyframe pairs from another street, sent as if the user were there: how many were counted.
Result<double> FalseAcceptances(int seed) {
  // A fresh server with this street's map, the keyframes from the other street at its poses.
  auto a = client::sim::StreetSimulator::Create(QuarterStreet(seed));
  auto b = client::sim::StreetSimulator::Create(QuarterStreet(seed + 100));
  if (!a.ok()) return a.status();
  if (!b.ok()) return b.status();
  auto session = SharedSession();
  if (!session.ok()) return session.status();
  server::MapServer& server = **session;
  for (int i = 0; i < 120; i += 2) {
    const FrameReply r =
        server.SubmitFrame(kHelper, FrameToProto((*a)->LeftRgbd(i), FrameEncoding{}));
    if (!r.status.ok()) return r.status;
  }
  double counted = 0;
  for (int i = 10; i < 110; i += 20) {
    for (int k : {0, kConfirmAfter}) {
      RgbdFrame wrong = (*b)->LeftRgbd(i + k);
      wrong.T_W_C = (*a)->LeftRgbd(i + k).T_W_C;  // where she would be on this street
      const Status s =
          server.ApplyCommand(kUser, client::KeyframeCommand(wrong, i + k, "periodic"));
      if (!s.ok()) return s;
      Progress("sharing: another street's keyframe at frame %d: %s\n", i + k, s.message().c_str());
      counted += s.message().find("corrected") != std::string::npos;
    }
  }
  return counted;
}

Result<Metrics> RunSharingEval(const SuiteOptions& options) {
  const int seed = options.seed > 0 ? options.seed : 1;
  Result<SharingRun> run = Walk(seed);
  if (!run.ok()) return run.status();
  Result<double> false_accepted = FalseAcceptances(seed);
  if (!false_accepted.ok()) return false_accepted.status();
  Progress("sharing: %llu accepted, %llu not, view jump %.2f cm\n",
           static_cast<unsigned long long>(run->accepted),
           static_cast<unsigned long long>(run->rejected), run->jump_cm);
  return Metrics{
      {"rel_pose_err_cm_median", Median(run->err_cm)},
      {"rel_pose_err_cm_max", Max(run->err_cm)},
      {"rel_pose_err_deg_median", Median(run->err_deg)},
      {"rel_pose_err_deg_max", Max(run->err_deg)},
      {"rel_pose_accepted", static_cast<double>(run->accepted)},
      {"rel_pose_rejected", static_cast<double>(run->rejected)},
      {"rel_pose_false_accepted", *false_accepted},
      {"view_jump_cm_max", run->jump_cm},
      {"view_jump_deg_max", run->jump_deg},
      {"user_view_within_8cm_percent",
       run->compared > 0 ? 100.0 * run->within / run->compared : NAN},
  };
}

}  // namespace

Suite SharingEvalSuite() {
  return {"sharing",
          "relative pose of a pose-only user on the simulated street (her own glasses pipeline "
          "plus injected drift, keyframe pairs every 60 frames): error after each accepted "
          "estimate, view jumps, her views against the truth, keyframes from another street",
          {"seed"},
          RunSharingEval};
}

}  // namespace paintbrush::bench
