#include "client/voice/audio.h"

#include <algorithm>
#include <cmath>

namespace paintbrush::client::voice {
namespace {

constexpr double kFullScale = 32768.0;
constexpr int kSincHalfTaps = 16;  // taps each side of the interpolated point, at the lower rate

int16_t Clip(double value) {
  return static_cast<int16_t>(std::clamp(std::lround(value), -32768L, 32767L));
}

double Sinc(double x) { return std::abs(x) < 1e-9 ? 1.0 : std::sin(M_PI * x) / (M_PI * x); }

// Power per 20 ms frame, full scale = 1.
std::vector<double> FramePowers(const Audio& audio) {
  const size_t frame = std::max<size_t>(1, static_cast<size_t>(audio.sample_rate / 50));
  std::vector<double> powers;
  for (size_t start = 0; start + frame <= audio.samples.size(); start += frame) {
    double sum = 0;
    for (size_t i = start; i < start + frame; ++i) {
      const double s = audio.samples[i] / kFullScale;
      sum += s * s;
    }
    powers.push_back(sum / static_cast<double>(frame));
  }
  return powers;
}

double Db(double power) { return 10.0 * std::log10(std::max(power, 1e-12)); }

// Unit-variance Gaussian noise, pink (Paul Kellet's 1/f filter) or white.
std::vector<double> UnitNoise(size_t count, bool pink, std::mt19937* random) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> noise(count);
  double b0 = 0, b1 = 0, b2 = 0, b3 = 0, b4 = 0, b5 = 0, b6 = 0;
  for (double& n : noise) {
    const double w = normal(*random);
    if (!pink) {
      n = w;
      continue;
    }
    b0 = 0.99886 * b0 + w * 0.0555179;
    b1 = 0.99332 * b1 + w * 0.0750759;
    b2 = 0.96900 * b2 + w * 0.1538520;
    b3 = 0.86650 * b3 + w * 0.3104856;
    b4 = 0.55000 * b4 + w * 0.5329522;
    b5 = -0.7616 * b5 - w * 0.0168980;
    n = b0 + b1 + b2 + b3 + b4 + b5 + b6 + w * 0.5362;
    b6 = w * 0.115926;
  }
  double power = 0;
  for (double n : noise) power += n * n;
  const double scale = count > 0 && power > 0 ? std::sqrt(static_cast<double>(count) / power) : 0;
  for (double& n : noise) n *= scale;
  return noise;
}

}  // namespace

Audio Resample(const Audio& audio, int rate) {
  if (audio.sample_rate == rate || audio.samples.empty()) {
    Audio copy = audio;
    copy.sample_rate = rate;
    return copy;
  }
  const double step = static_cast<double>(audio.sample_rate) / rate;  // input samples per output
  // Cut-off at 0.95 of the lower Nyquist frequency, in cycles per input sample.
  const double cutoff = 0.5 * 0.95 * std::min(1.0, 1.0 / step);
  const double half_width = kSincHalfTaps * std::max(1.0, step);
  const auto out_count = static_cast<size_t>(std::floor(audio.samples.size() / step));
  const auto in_count = static_cast<long>(audio.samples.size());
  Audio out;
  out.sample_rate = rate;
  out.samples.resize(out_count);
  for (size_t n = 0; n < out_count; ++n) {
    const double x = n * step;
    const long first = std::max(0L, static_cast<long>(std::ceil(x - half_width)));
    const long last = std::min(in_count - 1, static_cast<long>(std::floor(x + half_width)));
    double sum = 0;
    for (long k = first; k <= last; ++k) {
      const double d = x - static_cast<double>(k);
      const double window = 0.5 + 0.5 * std::cos(M_PI * d / half_width);  // Hann
      sum += audio.samples[static_cast<size_t>(k)] * 2 * cutoff * Sinc(2 * cutoff * d) * window;
    }
    out.samples[n] = Clip(sum);
  }
  return out;
}

Audio Silence(double seconds, int rate) {
  Audio out;
  out.sample_rate = rate;
  out.samples.assign(static_cast<size_t>(std::max(0.0, seconds) * rate), 0);
  return out;
}

void Append(const Audio& tail, Audio* head) {
  const Audio same_rate = Resample(tail, head->sample_rate);
  head->samples.insert(head->samples.end(), same_rate.samples.begin(), same_rate.samples.end());
}

double ActivePower(const Audio& audio) {
  const std::vector<double> powers = FramePowers(audio);
  if (powers.empty()) return 0;
  const double loudest = *std::max_element(powers.begin(), powers.end());
  if (loudest <= 0) return 0;
  double sum = 0;
  int count = 0;
  for (double p : powers) {
    if (Db(p) >= Db(loudest) - 30.0) {
      sum += p;
      ++count;
    }
  }
  return sum / count;
}

Audio AddNoise(const Audio& audio, double snr_db, bool pink, std::mt19937* random) {
  const double speech_power = ActivePower(audio);
  if (speech_power <= 0) return audio;
  const double rms = std::sqrt(speech_power / std::pow(10.0, snr_db / 10.0));
  const std::vector<double> noise = UnitNoise(audio.samples.size(), pink, random);
  Audio out = audio;
  for (size_t i = 0; i < out.samples.size(); ++i) {
    out.samples[i] = Clip(audio.samples[i] + noise[i] * rms * kFullScale);
  }
  return out;
}

Audio Noise(double seconds, int rate, double rms, bool pink, std::mt19937* random) {
  Audio out = Silence(seconds, rate);
  const std::vector<double> noise = UnitNoise(out.samples.size(), pink, random);
  for (size_t i = 0; i < out.samples.size(); ++i)
    out.samples[i] = Clip(noise[i] * rms * kFullScale);
  return out;
}

std::vector<SampleRange> SplitUtterances(const Audio& audio, double min_pause_s) {
  const std::vector<double> powers = FramePowers(audio);
  if (powers.empty()) return {};
  // The floor: the 10th percentile of frame levels (pauses), at least -70 dBFS.
  std::vector<double> sorted = powers;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 10, sorted.end());
  const double threshold_db = std::max(Db(sorted[sorted.size() / 10]), -70.0) + 12.0;
  const size_t frame = std::max<size_t>(1, static_cast<size_t>(audio.sample_rate / 50));
  const auto pause_frames = static_cast<size_t>(std::ceil(min_pause_s * 50));
  const auto pad = static_cast<size_t>(0.2 * audio.sample_rate);
  std::vector<SampleRange> utterances;
  size_t start = 0, last_loud = 0;
  bool open = false;
  const auto close = [&] {
    // Bursts shorter than 0.15 s are clicks, not words.
    if ((last_loud + 1 - start) * frame >= static_cast<size_t>(0.15 * audio.sample_rate)) {
      utterances.push_back({start * frame > pad ? start * frame - pad : 0,
                            std::min(audio.samples.size(), (last_loud + 1) * frame + pad)});
    }
    open = false;
  };
  for (size_t f = 0; f < powers.size(); ++f) {
    const bool loud = Db(powers[f]) >= threshold_db;
    if (loud && !open) {
      open = true;
      start = f;
    }
    if (loud) last_loud = f;
    if (open && !loud && f - last_loud >= pause_frames) close();
  }
  if (open) close();
  return utterances;
}

}  // namespace paintbrush::client::voice
