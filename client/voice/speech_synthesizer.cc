#include "client/voice/speech_synthesizer.h"

#include <espeak-ng/speak_lib.h>

#include <cstring>

namespace paintbrush::client::voice {
namespace {

std::mutex& EspeakLock() {
  static std::mutex lock;
  return lock;
}

// Where the samples of the sentence being synthesised go (under EspeakLock). Not the events'
// user_data: chunks whose event list holds only its terminator do not carry it.
Audio* collecting = nullptr;

int Collect(short* samples, int count, espeak_EVENT* /*events*/) {
  if (samples != nullptr && count > 0 && collecting != nullptr) {
    collecting->samples.insert(collecting->samples.end(), samples, samples + count);
  }
  return 0;  // continue
}

}  // namespace

Result<std::unique_ptr<SpeechSynthesizer>> SpeechSynthesizer::Create() {
  std::lock_guard<std::mutex> hold(EspeakLock());
  static int rate = 0;  // espeak-ng is initialised once per process
  if (rate <= 0) {
    rate = espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 500, nullptr, 0);
    if (rate <= 0) {
      return Status(StatusCode::kUnavailable,
                    "espeak-ng did not start (is the espeak-ng-data package installed?)");
    }
    espeak_SetSynthCallback(Collect);
  }
  return std::unique_ptr<SpeechSynthesizer>(new SpeechSynthesizer(rate));
}

Result<Audio> SpeechSynthesizer::Synthesize(const std::string& text,
                                            const SpeechVoice& voice) const {
  if (voice.rate_wpm < espeakRATE_MINIMUM || voice.rate_wpm > espeakRATE_MAXIMUM) {
    return Status(StatusCode::kInvalidArgument,
                  "speech rate " + std::to_string(voice.rate_wpm) + " wpm is outside 80..450");
  }
  if (voice.pitch < 0 || voice.pitch > 100) {
    return Status(StatusCode::kInvalidArgument,
                  "speech pitch " + std::to_string(voice.pitch) + " is outside 0..100");
  }
  std::lock_guard<std::mutex> hold(EspeakLock());
  if (espeak_SetVoiceByName(voice.name.c_str()) != EE_OK) {
    return Status(StatusCode::kInvalidArgument, "espeak-ng has no voice \"" + voice.name + "\"");
  }
  espeak_SetParameter(espeakRATE, voice.rate_wpm, 0);
  espeak_SetParameter(espeakPITCH, voice.pitch, 0);
  Audio audio;
  audio.sample_rate = sample_rate_;
  collecting = &audio;
  const espeak_ERROR error = espeak_Synth(text.c_str(), text.size() + 1, 0, POS_CHARACTER, 0,
                                          espeakCHARS_UTF8, nullptr, nullptr);
  const espeak_ERROR finished = espeak_Synchronize();
  collecting = nullptr;
  if (error != EE_OK || finished != EE_OK) {
    return Status(StatusCode::kInternal, "espeak-ng failed to synthesise \"" + text + "\"");
  }
  return audio;
}

}  // namespace paintbrush::client::voice
