#include "client/voice/glasses_cues.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/frame_codec.h"

namespace paintbrush::client::voice {
namespace {

// Distance over the ground (camera convention: y down), as ObjectCue measures it.
double GroundDistance(const Eigen::Isometry3d& T_W_U, const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d p_U = T_W_U.inverse() * p_W;
  return std::hypot(p_U.x(), p_U.z());
}

std::string ObjectKey(const CueObject& object) { return "object " + std::to_string(object.id); }

}  // namespace

GlassesCues::GlassesCues(const GlassesCuesConfig& config, const SpeechSynthesizer* synthesizer)
    : config_(config), feedback_(config.feedback, synthesizer) {}

Status GlassesCues::OnRecognition(const Recognition& heard, double t_s) {
  Cue cue;
  cue.priority = CuePriority::kConfirmation;
  if (!heard.accepted) {
    ++counts_.rejected;
    std::fprintf(stderr, "paintbrush-client: rejected \"%s\" at %.2f s: %s\n", heard.words.c_str(),
                 t_s, heard.rejected_because.c_str());
    cue.text = "not understood";
  } else {
    ++counts_.confirmations;
    cue.text = heard.request.kind == SpokenRequest::Kind::kCommand ? heard.request.confirmation
                                                                   : Answer(heard.request);
  }
  Result<CueOutcome> offered = feedback_.Offer(cue, t_s);
  return offered.ok() ? Status::Ok() : offered.status();
}

std::string GlassesCues::Answer(const SpokenRequest& request) const {
  if (request.kind == SpokenRequest::Kind::kWhatIsThis) {
    return pointed_class_.empty() ? "nothing known under the dot"
                                  : "this is " + SpokenClassName(pointed_class_);
  }
  const std::string spoken = SpokenClassName(request.class_name);
  const CueObject* nearest = Nearest(request.class_name);
  if (nearest == nullptr) return "no " + spoken + " known";
  return ObjectCue(spoken, nearest->p_W, T_W_U_, config_.feedback).text;
}

const CueObject* GlassesCues::Nearest(const std::string& class_name) const {
  const CueObject* nearest = nullptr;
  double best_m = INFINITY;
  for (const CueObject& object : objects_.objects()) {
    const double d_m = GroundDistance(T_W_U_, object.p_W);
    if (object.class_name == class_name && d_m < best_m) {
      best_m = d_m;
      nearest = &object;
    }
  }
  return have_pose_ ? nearest : nullptr;
}

Status GlassesCues::OnView(const proto::RaycastView& view, double t_s) {
  const std::string& pointed = view.pointed_class();
  if (!pointed.empty() && pointed != pointed_class_) {
    pointed_class_ = pointed;
    ++counts_.class_under_dot;
    Result<CueOutcome> offered =
        feedback_.Offer({CuePriority::kClassUnderDot, SpokenClassName(pointed), ""}, t_s);
    if (!offered.ok()) return offered.status();
  }
  if (!view.has_t_w_c()) return Status::Ok();
  Result<Eigen::Isometry3d> T_W_U = PoseFromProto(view.t_w_c());
  if (!T_W_U.ok()) return T_W_U.status();
  return OnPose(*T_W_U, t_s);
}

Status GlassesCues::OnPose(const Eigen::Isometry3d& T_W_U, double t_s) {
  T_W_U_ = T_W_U;
  have_pose_ = true;
  std::vector<std::pair<double, const CueObject*>> in_range;
  for (const CueObject& object : objects_.objects()) {
    const double d_m = GroundDistance(T_W_U, object.p_W);
    if (d_m <= config_.object_range_m) in_range.emplace_back(d_m, &object);
  }
  std::sort(in_range.begin(), in_range.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  bool object_offered = false;  // one object cue per pose: the timeline has one waiting slot
  for (const auto& [d_m, object] : in_range) {
    Cue cue = ObjectCue(SpokenClassName(object->class_name), object->p_W, T_W_U, config_.feedback);
    const bool warning = cue.priority == CuePriority::kWarning;
    if (!warning && object_offered) continue;
    cue.key = (warning ? "near " : "") + ObjectKey(*object);
    Result<CueOutcome> offered = feedback_.Offer(cue, t_s);
    if (!offered.ok()) return offered.status();
    if (*offered == CueOutcome::kDroppedRepeat || *offered == CueOutcome::kDroppedLowerPriority) {
      continue;
    }
    ++(warning ? counts_.warnings : counts_.objects);
    object_offered = object_offered || !warning;
  }
  return Status::Ok();
}

}  // namespace paintbrush::client::voice
