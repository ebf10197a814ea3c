// What the glasses say, decided in the client's loop: confirmations of recognised commands (a
// rejected utterance is logged and counted, and "not understood" is spoken), the class under the
// laser dot when it changes (interactive highlight: the server names it in each view), the
// answers to "what is this" and "where is the nearest CLASS", and cues about the objects around
// the user's pose, nearest first, with a warning for a near obstacle that interrupts anything
// else. Everything goes onto one SpokenFeedback timeline.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "client/voice/speech_recognizer.h"
#include "client/voice/spoken_feedback.h"
#include "common/status.h"
#include "proto/view.pb.h"

namespace paintbrush::client::voice {

// An object the user may hear about, in the world frame.
struct CueObject {
  uint64_t id = 0;
  std::string class_name;  // as the map spells it ("bus_stop")
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
};

// Where the cue code takes objects from: the client fills it whenever objects arrive (the
// server's object layer, a robot's detectors). NOT thread safe.
class ObjectBoard {
 public:
  // Replaces what is known with `objects`.
  void Update(std::vector<CueObject> objects) { objects_ = std::move(objects); }
  const std::vector<CueObject>& objects() const { return objects_; }

 private:
  std::vector<CueObject> objects_;
};

struct GlassesCuesConfig {
  FeedbackConfig feedback;
  double object_range_m = 6.0;  // objects farther than this (over the ground) are not cued
};

// What was said and what was not, for the client's summary.
struct CueCounts {
  int confirmations = 0;  // recognised commands and questions confirmed or answered
  int rejected = 0;       // utterances not understood (reported, nothing sent)
  int class_under_dot = 0;
  int objects = 0;
  int warnings = 0;
};

// NOT thread safe.
class GlassesCues {
 public:
  // `synthesizer` is not owned and must outlive this object.
  GlassesCues(const GlassesCuesConfig& config, const SpeechSynthesizer* synthesizer);

  // An utterance at `t_s`: its confirmation, the answer to a question, or (rejected) a line on
  // stderr with the reason, a count and "not understood". Errors as SpokenFeedback::Offer.
  Status OnRecognition(const Recognition& heard, double t_s);
  // A view at `t_s`: the class under the dot when it changed to another class, then cues about
  // the objects around the view's pose. Errors as SpokenFeedback::Offer.
  Status OnView(const proto::RaycastView& view, double t_s);
  // Cues about the objects around a user at T_W_U: a warning for each one nearer than
  // warning_distance_m, then the nearest one in range not cued within repeat_interval_s.
  Status OnPose(const Eigen::Isometry3d& T_W_U, double t_s);

  ObjectBoard* objects() { return &objects_; }
  // The timeline so far; Flush() first to include a cue still waiting.
  SpokenFeedback& feedback() { return feedback_; }
  const CueCounts& counts() const { return counts_; }

 private:
  // The spoken answer to a question.
  std::string Answer(const SpokenRequest& request) const;
  // The nearest object of `class_name` to the last pose, or nullptr.
  const CueObject* Nearest(const std::string& class_name) const;

  const GlassesCuesConfig config_;
  SpokenFeedback feedback_;
  ObjectBoard objects_;
  CueCounts counts_;
  std::string pointed_class_;  // the last class under the dot (an empty dot keeps it)
  Eigen::Isometry3d T_W_U_ = Eigen::Isometry3d::Identity();
  bool have_pose_ = false;
};

}  // namespace paintbrush::client::voice
