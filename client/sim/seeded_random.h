// Deterministic random numbers for the procedural scene and trajectory: the same seed gives the
// same numbers on every platform and standard library (std:: distributions do not promise that).
#pragma once

#include <cstdint>

namespace paintbrush::client {

// SplitMix64 (Steele, Lea, Flood 2014). Value type; NOT thread safe (each user keeps its own).
class SeededRandom {
 public:
  // `stream` separates independent uses of one seed (layout, trajectory, ...).
  explicit SeededRandom(uint64_t seed, uint64_t stream = 0)
      : state_(seed * 0x9E3779B97F4A7C15ull + stream * 0xD1B54A32D192ED03ull +
               0x632BE59BD9B4E019ull) {}

  uint64_t NextU64() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1), 53 random bits.
  double Uniform01() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform01(); }
  // Uniform integer in [lo, hi] (hi ≥ lo); the tiny modulo bias is irrelevant here.
  int UniformInt(int lo, int hi) {
    return lo + static_cast<int>(NextU64() % static_cast<uint64_t>(hi - lo + 1));
  }

 private:
  uint64_t state_;
};

}  // namespace paintbrush::client
