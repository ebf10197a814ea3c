// paintbrush-client's voice: the spoken commands of a recording (file, WAV stream or ALSA
// device) become text commands in ClientOptions.commands, the very ones `--command` adds; while
// the client streams, each view is handed over so that the glasses say what changed (the class
// under the laser dot, objects around the user, near-obstacle warnings). What was understood (or
// not) and the cues go onto one timeline, written or played to voice.speak_out at the end.
#pragma once

#include <chrono>
#include <memory>
#include <optional>

#include "client/voice/glasses_cues.h"
#include "client/voice/speech_recognizer.h"
#include "client/voice/spoken_feedback.h"
#include "common/status.h"
#include "proto/client_options.pb.h"
#include "proto/view.pb.h"

namespace paintbrush::client::voice {

// The recogniser and feedback settings of the options, defaults filled in.
RecognizerConfig RecognizerConfigOf(const proto::VoiceOptions& options);
FeedbackConfig FeedbackConfigOf(const proto::VoiceOptions& options);
GlassesCuesConfig GlassesCuesConfigOf(const proto::VoiceOptions& options);

// The recording voice.recording names, read or captured.
Result<Audio> ReadRecording(const proto::VoiceOptions& options);

// The voice of one paintbrush-client run. Without voice.recording and voice.speak_out it does
// nothing. NOT thread safe.
class GlassesVoice {
 public:
  // UNAVAILABLE when espeak-ng cannot start.
  static Result<std::unique_ptr<GlassesVoice>> Create(const proto::VoiceOptions& options);

  // When voice.recording is set: recognises its utterances over voice.classes (and the classes
  // spoken labels create), appends the accepted commands to options->commands as text, reports
  // every utterance on stderr (rejected ones with the reason, counted) and confirms each at the
  // time it ended. Errors: the recording cannot be read, the models cannot be loaded, a class
  // cannot be pronounced.
  Status AddSpokenCommands(proto::ClientOptions* options);
  // A view that came back while streaming; its time is the recording's length plus the time
  // since the first view. Errors as GlassesCues::OnView.
  Status OnView(const proto::RaycastView& view);
  // Objects the client learnt of (the cues take them from here).
  ObjectBoard* objects() { return cues_->objects(); }
  const GlassesCues& cues() const { return *cues_; }

  // Says what still waits, prints the counts and writes or plays the timeline to
  // voice.speak_out (when set).
  Status Finish();

 private:
  GlassesVoice(const proto::VoiceOptions& options, std::unique_ptr<SpeechSynthesizer> synthesizer);

  const proto::VoiceOptions options_;
  std::unique_ptr<SpeechSynthesizer> synthesizer_;
  std::unique_ptr<GlassesCues> cues_;
  double recording_s_ = 0;  // where the streaming part of the timeline starts
  std::optional<std::chrono::steady_clock::time_point> first_view_;
};

}  // namespace paintbrush::client::voice
