#include "client/voice/spoken_feedback.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace paintbrush::client::voice {
namespace {

constexpr const char* kNumberWords[] = {
    "zero",     "one",     "two",     "three",     "four",     "five",     "six",
    "seven",    "eight",   "nine",    "ten",       "eleven",   "twelve",   "thirteen",
    "fourteen", "fifteen", "sixteen", "seventeen", "eighteen", "nineteen", "twenty"};

std::string Seconds(double t_s) {
  char text[32];
  std::snprintf(text, sizeof(text), "t=%.2fs", t_s);
  return text;
}

}  // namespace

std::string SpokenDistance(double metres) {
  if (metres < 0.75) return "less than a metre";
  const long whole = std::lround(metres);
  if (whole == 1) return "one metre";
  if (whole <= 20) return std::string(kNumberWords[whole]) + " metres";
  return std::to_string(whole) + " metres";
}

std::string SpokenDirection(const Eigen::Vector3d& p_U) {
  // Bearing in the horizontal plane: 0 straight ahead (+z), positive to the right (+x).
  const double bearing_deg = std::atan2(p_U.x(), p_U.z()) * 180.0 / M_PI;
  const double off = std::abs(bearing_deg);
  const std::string side = bearing_deg > 0 ? "right" : "left";
  if (off < 15) return "ahead";
  if (off < 60) return "ahead " + side;
  if (off < 120) return side;
  if (off < 165) return "behind " + side;
  return "behind";
}

Cue ObjectCue(const std::string& class_name, const Eigen::Vector3d& p_W,
              const Eigen::Isometry3d& T_W_U, const FeedbackConfig& config) {
  const Eigen::Vector3d p_U = T_W_U.inverse() * p_W;
  // Distance over the ground: how far the user walks, whatever the object's height.
  const double distance_m = std::hypot(p_U.x(), p_U.z());
  const std::string where = SpokenDistance(distance_m) + ", " + SpokenDirection(p_U);
  Cue cue;
  if (distance_m < config.warning_distance_m) {
    cue.priority = CuePriority::kWarning;
    cue.text = "careful, " + class_name + ", " + where;
  } else {
    cue.priority = CuePriority::kObject;
    cue.text = class_name + ", " + where;
  }
  cue.key = cue.text;
  return cue;
}

SpokenFeedback::SpokenFeedback(const FeedbackConfig& config, const SpeechSynthesizer* synthesizer)
    : config_(config), synthesizer_(synthesizer) {
  timeline_.sample_rate = synthesizer->SampleRate();
}

Result<CueOutcome> SpokenFeedback::Offer(const Cue& cue, double t_s) {
  if (t_s < last_t_s_) {
    return Status(StatusCode::kInvalidArgument,
                  "cue at " + Seconds(t_s) + " is before the last " + Seconds(last_t_s_));
  }
  Advance(t_s);
  last_t_s_ = t_s;
  for (const auto& [key, when] : recent_) {
    if (!cue.key.empty() && key == cue.key && t_s - when < config_.repeat_interval_s) {
      return CueOutcome::kDroppedRepeat;
    }
  }
  const bool busy = t_s < busy_until_s_ + config_.min_gap_s;
  if (cue.priority == CuePriority::kWarning) {
    const bool speaking = t_s < busy_until_s_;
    if (Status s = Start(cue, t_s); !s.ok()) return s;
    return speaking ? CueOutcome::kInterrupting : CueOutcome::kSpoken;
  }
  if (!busy && !waiting_) {
    if (Status s = Start(cue, t_s); !s.ok()) return s;
    return CueOutcome::kSpoken;
  }
  if (waiting_ && waiting_->priority > cue.priority) return CueOutcome::kDroppedLowerPriority;
  waiting_ = cue;
  return CueOutcome::kQueued;
}

void SpokenFeedback::Advance(double t_s) {
  const double turn_s = std::max(last_t_s_, busy_until_s_ + config_.min_gap_s);
  if (waiting_ && turn_s <= t_s) {
    const Cue cue = *waiting_;
    waiting_.reset();
    (void)Start(cue, turn_s);  // a queued cue was synthesisable text when offered
  }
}

void SpokenFeedback::Flush() {
  if (waiting_) Advance(std::max(last_t_s_, busy_until_s_ + config_.min_gap_s));
}

Status SpokenFeedback::Start(const Cue& cue, double t_s) {
  Result<Audio> speech = synthesizer_->Synthesize(cue.text, config_.voice);
  if (!speech.ok()) return speech.status();
  const auto at = static_cast<size_t>(std::llround(t_s * timeline_.sample_rate));
  // Before `at`: silence up to it, or the interrupted cue cut there.
  timeline_.samples.resize(at, 0);
  Append(*speech, &timeline_);
  busy_until_s_ = timeline_.DurationS();
  recent_.emplace_back(cue.key, t_s);
  log_.push_back(Seconds(t_s) + ": " + cue.text);
  return Status::Ok();
}

}  // namespace paintbrush::client::voice
