// Text to speech with espeak-ng, synthesised into a buffer (never played by espeak itself), so
// that cues can be queued, mixed into a WAV file or sent to an audio device, and the evaluation
// can synthesise the grammar's commands.
#pragma once

#include <memory>
#include <mutex>
#include <string>

#include "client/voice/audio.h"
#include "common/status.h"

namespace paintbrush::client::voice {

// How a sentence is spoken.
struct SpeechVoice {
  std::string name = "en-us";  // an espeak-ng voice, optionally with a variant: "en-gb+f3"
  int rate_wpm = 175;          // words per minute, 80..450
  int pitch = 50;              // 0..100
};

// espeak-ng keeps one global state per process, so every instance shares it behind one lock.
// Thread safe.
class SpeechSynthesizer {
 public:
  // UNAVAILABLE when espeak-ng cannot start (its data folder missing).
  static Result<std::unique_ptr<SpeechSynthesizer>> Create();

  // The sentence as audio at SampleRate(). INVALID_ARGUMENT for an unknown voice or a rate or
  // pitch out of range. Thread safe.
  Result<Audio> Synthesize(const std::string& text, const SpeechVoice& voice) const;

  int SampleRate() const { return sample_rate_; }

 private:
  explicit SpeechSynthesizer(int sample_rate) : sample_rate_(sample_rate) {}
  int sample_rate_;
};

}  // namespace paintbrush::client::voice
