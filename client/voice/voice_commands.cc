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

Audio Piece(const Audio& recording, const SampleRange& range) {
  Audio piece;
  piece.sample_rate = recording.sample_rate;
  piece.samples.assign(recording.samples.begin() + static_cast<long>(range.begin),
                       recording.samples.begin() + static_cast<long>(range.end));
  return piece;
}

}  // namespace

RecognizerConfig RecognizerConfigOf(const proto::VoiceOptions& options) {
  RecognizerConfig config;
  if (!options.acoustic_model().empty()) config.acoustic_model = options.acoustic_model();
  if (!options.dictionary().empty()) config.dictionary = options.dictionary();
  if (options.min_confidence() != 0) config.min_confidence = options.min_confidence();
  if (!options.language_model().empty()) config.language_model = options.language_model();
  if (options.max_open_disagreement() != 0) {
    config.max_open_disagreement = options.max_open_disagreement();
  }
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

GlassesCuesConfig GlassesCuesConfigOf(const proto::VoiceOptions& options) {
  GlassesCuesConfig config;
  config.feedback = FeedbackConfigOf(options);
  if (options.object_cue_range_m() != 0) config.object_range_m = options.object_cue_range_m();
  return config;
}

Result<Audio> ReadRecording(const proto::VoiceOptions& options) {
  if (IsAlsa(options.recording())) {
    const double seconds = options.capture_s() > 0 ? options.capture_s() : 5.0;
    return CaptureFromAlsa(AlsaDevice(options.recording()), seconds);
  }
  return ReadWavFile(options.recording());
}

Result<std::unique_ptr<GlassesVoice>> GlassesVoice::Create(const proto::VoiceOptions& options) {
  std::unique_ptr<SpeechSynthesizer> synthesizer;
  if (!options.recording().empty() || !options.speak_out().empty()) {
    auto created = SpeechSynthesizer::Create();
    if (!created.ok()) return created.status();
    synthesizer = std::move(created).value();
  }
  return std::unique_ptr<GlassesVoice>(new GlassesVoice(options, std::move(synthesizer)));
}

GlassesVoice::GlassesVoice(const proto::VoiceOptions& options,
                           std::unique_ptr<SpeechSynthesizer> synthesizer)
    : options_(options), synthesizer_(std::move(synthesizer)) {
  if (synthesizer_) {
    cues_ = std::make_unique<GlassesCues>(GlassesCuesConfigOf(options), synthesizer_.get());
  }
}

Status GlassesVoice::AddSpokenCommands(proto::ClientOptions* options) {
  if (options_.recording().empty()) return Status::Ok();
  Result<Audio> recording = ReadRecording(options_);
  if (!recording.ok()) return recording.status();
  recording_s_ = recording->DurationS();
  auto recognizer = SpeechRecognizer::Create(
      RecognizerConfigOf(options_), {options_.classes().begin(), options_.classes().end()});
  if (!recognizer.ok()) return recognizer.status();
  for (const SampleRange& range : SplitUtterances(*recording)) {
    const Recognition heard = (*recognizer)->Recognize(Piece(*recording, range));
    const double end_s = static_cast<double>(range.end) / recording->sample_rate;
    const std::string outcome = !heard.accepted ? "rejected"
                                : heard.request.kind == SpokenRequest::Kind::kCommand
                                    ? heard.request.command_text
                                    : "answered on the glasses";
    std::fprintf(stderr, "paintbrush-client: heard \"%s\" (confidence %.1f) at %.2f s: %s\n",
                 heard.words.c_str(), heard.confidence, end_s, outcome.c_str());
    if (heard.accepted && heard.request.kind == SpokenRequest::Kind::kCommand) {
      options->add_commands(heard.request.command_text);
      // A class the helper just created is recognisable in the next utterance.
      if (!heard.request.label_class.empty()) {
        if (Status s = (*recognizer)->AddClass(heard.request.label_class); !s.ok()) return s;
      }
    }
    if (Status s = cues_->OnRecognition(heard, end_s); !s.ok()) return s;
  }
  return Status::Ok();
}

Status GlassesVoice::OnView(const proto::RaycastView& view) {
  if (!cues_) return Status::Ok();
  const auto now = std::chrono::steady_clock::now();
  if (!first_view_) first_view_ = now;
  const double t_s = recording_s_ + std::chrono::duration<double>(now - *first_view_).count();
  return cues_->OnView(view, t_s);
}

Status GlassesVoice::Finish() {
  if (!cues_) return Status::Ok();
  cues_->feedback().Flush();
  const CueCounts& n = cues_->counts();
  std::fprintf(stderr,
               "paintbrush-client: voice: %d confirmed, %d rejected, %d class-under-dot cues, "
               "%d object cues, %d warnings\n",
               n.confirmations, n.rejected, n.class_under_dot, n.objects, n.warnings);
  for (const std::string& line : cues_->feedback().Log()) {
    std::fprintf(stderr, "paintbrush-client: said at %s\n", line.c_str());
  }
  if (options_.speak_out().empty()) return Status::Ok();
  return WriteOrPlay(options_.speak_out(), cues_->feedback().Timeline());
}

}  // namespace paintbrush::client::voice
