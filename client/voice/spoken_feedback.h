// Spoken feedback for the glasses' wearer: confirmations of commands, the class under the laser
// dot, and cues about objects around the user ("door, two metres, ahead left"). Cues are
// prioritised and rate-limited on one timeline: a near-obstacle warning interrupts whatever is
// being said; other cues wait for silence, keep a minimum gap, and the same cue is not repeated
// within a while. The timeline is the audio a device would play; it is written as a WAV file.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "client/voice/audio.h"
#include "client/voice/speech_synthesizer.h"
#include "common/status.h"

namespace paintbrush::client::voice {

// Lowest first: a waiting cue of higher priority replaces one of lower priority.
enum class CuePriority { kClassUnderDot = 0, kConfirmation = 1, kObject = 2, kWarning = 3 };

struct Cue {
  CuePriority priority = CuePriority::kConfirmation;
  std::string text;
  std::string key;  // cues with the same key are not repeated within repeat_interval_s
};

struct FeedbackConfig {
  SpeechVoice voice;
  double min_gap_s = 0.5;           // silence between two cues (a warning does not wait)
  double repeat_interval_s = 5.0;   // the same key again only after this long
  double warning_distance_m = 1.5;  // objects nearer than this are warnings
};

// The words of an object cue for an object of `class_name` at `p_W`, heard by a user whose
// head pose is T_W_U (camera convention: x right, y down, z ahead): "door, two metres, ahead
// left"; a warning ("careful, door, one metre, ahead") when nearer than warning_distance_m.
Cue ObjectCue(const std::string& class_name, const Eigen::Vector3d& p_W,
              const Eigen::Isometry3d& T_W_U, const FeedbackConfig& config);

// Distance as spoken: "less than a metre", "one metre", "two metres" ... "twenty metres", then
// in digits.
std::string SpokenDistance(double metres);
// Direction of a point in the user's frame: "ahead", "ahead left", "left", "behind left",
// "behind", and the same to the right.
std::string SpokenDirection(const Eigen::Vector3d& p_U);

// Outcome of offering a cue.
enum class CueOutcome {
  kSpoken,                // started at once
  kQueued,                // waits for silence (replacing a waiting cue of no higher priority)
  kInterrupting,          // a warning that cut the cue being spoken
  kDroppedRepeat,         // the same key was spoken less than repeat_interval_s ago
  kDroppedLowerPriority,  // a cue of higher priority is waiting
};

// NOT thread safe.
class SpokenFeedback {
 public:
  // `synthesizer` is not owned and must outlive this object.
  SpokenFeedback(const FeedbackConfig& config, const SpeechSynthesizer* synthesizer);

  // Offers a cue at time `t_s` (seconds on the caller's clock, not decreasing). Plays queued
  // cues whose turn came before `t_s` first. INVALID_ARGUMENT when `t_s` goes back or the text
  // cannot be synthesised.
  Result<CueOutcome> Offer(const Cue& cue, double t_s);
  // Plays the waiting cue when its turn has come by `t_s`.
  void Advance(double t_s);
  // Plays whatever still waits (end of the session).
  void Flush();

  // The timeline so far: silence between cues, interrupted cues cut where the warning starts.
  const Audio& Timeline() const { return timeline_; }
  // The cues as spoken, "t=1.20s: door, two metres, ahead left", for logs and tests.
  const std::vector<std::string>& Log() const { return log_; }

 private:
  Status Start(const Cue& cue, double t_s);

  const FeedbackConfig config_;
  const SpeechSynthesizer* synthesizer_;
  Audio timeline_;
  double busy_until_s_ = -1e9;  // the end of the cue being spoken (long ago: none yet)
  double last_t_s_ = 0;
  std::optional<Cue> waiting_;
  std::vector<std::pair<std::string, double>> recent_;  // key, when spoken
  std::vector<std::string> log_;
};

}  // namespace paintbrush::client::voice
