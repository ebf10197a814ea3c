#include "client/voice/voice_commands.h"

#include <cstdio>

#include "client/voice/alsa_device.h"
#include "client/voice/wav_io.h"

namespace paintbrush::client::voice {
namespace {

constexpr char kAlsaPrefix[] = "alsa:";

bool IsAlsa(const std::string& target) { return target.rfind(kAlsaPrefix, 0) == 0; }
std::string AlsaDevice(const std::string& target) { return target.substr(sizeof(kAlsaPrefix) - 1); }

Status WriteOrPlay(const std::string& target, const Audio& audio) {
  if (IsAlsa(target)) return PlayOnAlsa(AlsaDevice(target), audio);
  return WriteWavFile(target, audio);
}

}  // namespace

RecognizerConfig RecognizerConfigOf(const proto::VoiceOptions& options) {
  RecognizerConfig config;
  if (!options.acoustic_model().empty()) config.acoustic_model = options.acoustic_model();
  if (!options.dictionary().empty()) config.dictionary = options.dictionary();
  if (options.min_confidence() != 0) config.min_confidence = options.min_confidence();
  return config;
}

FeedbackConfig FeedbackConfigOf(const proto::VoiceOptions& options) {
  FeedbackConfig config;
  if (!options.speech_voice().empty()) config.voice.name = options.speech_voice();
  if (options.speech_rate_wpm() != 0) config.voice.rate_wpm = options.speech_rate_wpm();
  if (options.cue_gap_s() != 0) config.min_gap_s = options.cue_gap_s();
  if (options.cue_repeat_interval_s() != 0) {
    config.repeat_interval_s = options.cue_repeat_interval_s();
  }
  if (options.warning_distance_m() != 0) config.warning_distance_m = options.warning_distance_m();
  return config;
}

Result<Audio> ReadRecording(const proto::VoiceOptions& options) {
  if (IsAlsa(options.recording())) {
    const double seconds = options.capture_s() > 0 ? options.capture_s() : 5.0;
    return CaptureFromAlsa(AlsaDevice(options.recording()), seconds);
  }
  return ReadWavFile(options.recording());
}

Cue ConfirmationCue(const Recognition& recognition) {
  Cue cue;
  cue.priority = CuePriority::kConfirmation;
  if (!recognition.accepted) {
    cue.text = "not understood";
    return cue;
  }
  cue.text = recognition.request.confirmation;
  return cue;
}

Status AddSpokenCommands(proto::ClientOptions* options) {
  const proto::VoiceOptions& voice = options->voice();
  if (voice.recording().empty()) return Status::Ok();
  Result<Audio> recording = ReadRecording(voice);
  if (!recording.ok()) return recording.status();
  auto recognizer = SpeechRecognizer::Create(RecognizerConfigOf(voice),
                                             {voice.classes().begin(), voice.classes().end()});
  if (!recognizer.ok()) return recognizer.status();
  auto synthesizer = SpeechSynthesizer::Create();
  if (!synthesizer.ok()) return synthesizer.status();
  SpokenFeedback feedback(FeedbackConfigOf(voice), synthesizer->get());
  for (const SampleRange& range : SplitUtterances(*recording)) {
    Audio piece;
    piece.sample_rate = recording->sample_rate;
    piece.samples.assign(recording->samples.begin() + static_cast<long>(range.begin),
                         recording->samples.begin() + static_cast<long>(range.end));
    const Recognition heard = (*recognizer)->Recognize(piece);
    const double end_s = static_cast<double>(range.end) / recording->sample_rate;
    std::fprintf(stderr, "paintbrush-client: heard \"%s\" (confidence %.1f) at %.2f s: %s\n",
                 heard.words.c_str(), heard.confidence, end_s,
                 heard.accepted ? heard.request.command_text.c_str()
                                : ("rejected, " + heard.rejected_because).c_str());
    if (heard.accepted && heard.request.kind == SpokenRequest::Kind::kCommand) {
      options->add_commands(heard.request.command_text);
      // A class the helper just created is recognisable in the next utterance.
      if (!heard.request.label_class.empty()) {
        if (Status s = (*recognizer)->AddClass(heard.request.label_class); !s.ok()) return s;
      }
    }
    if (Result<CueOutcome> offered = feedback.Offer(ConfirmationCue(heard), end_s); !offered.ok()) {
      return offered.status();
    }
  }
  feedback.Flush();
  if (voice.speak_out().empty()) return Status::Ok();
  return WriteOrPlay(voice.speak_out(), feedback.Timeline());
}

}  // namespace paintbrush::client::voice
