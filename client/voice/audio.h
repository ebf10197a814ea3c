// Mono 16-bit audio as the voice module passes it around (synthesised speech, microphone input,
// spoken cues), and the few signal operations it needs: resampling to the recogniser's rate,
// mixing, noise at a given SNR and cutting a recording into utterances at pauses.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace paintbrush::client::voice {

// Value type.
struct Audio {
  int sample_rate = 16000;       // Hz
  std::vector<int16_t> samples;  // mono

  double DurationS() const {
    return sample_rate > 0 ? static_cast<double>(samples.size()) / sample_rate : 0.0;
  }
};

// The audio at `rate` Hz (windowed-sinc interpolation, low-passed below the lower Nyquist
// frequency); a copy when the rate is already `rate`.
Audio Resample(const Audio& audio, int rate);

// `seconds` of digital silence at `rate`.
Audio Silence(double seconds, int rate);

// Appends `tail` (resampled to `head`'s rate when it differs).
void Append(const Audio& tail, Audio* head);

// Mean power of the samples (full scale = 1) above the level that separates speech from the
// pauses around it: frames within 30 dB of the loudest 20 ms frame. 0 for silence.
double ActivePower(const Audio& audio);

// The audio with Gaussian noise added so that ActivePower(speech) / noise power = `snr_db`.
// Pink noise (1/f, the spectrum of wind and traffic) when `pink`, white otherwise. Silence is
// returned as it is (no speech power to measure against).
Audio AddNoise(const Audio& audio, double snr_db, bool pink, std::mt19937* random);

// Noise alone: `seconds` at `rate` with the given RMS (full scale = 1).
Audio Noise(double seconds, int rate, double rms, bool pink, std::mt19937* random);

// Where the speech in a recording is: [begin, end) sample ranges of utterances separated by at
// least `min_pause_s` below the speech threshold (an adaptive floor plus 12 dB), each padded by
// 0.2 s. Nothing for silence or steady noise without louder bursts.
struct SampleRange {
  size_t begin = 0, end = 0;
};
std::vector<SampleRange> SplitUtterances(const Audio& audio, double min_pause_s = 0.5);

}  // namespace paintbrush::client::voice
