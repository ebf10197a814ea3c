#include "client/sim/procedural_texture.h"

#include <algorithm>
#include <cmath>
#if defined(__SSE4_1__)
#include <smmintrin.h>
#endif

namespace paintbrush::client::sim {
namespace {

// Fine grain: three octaves, 1.2 cm to 15 cm, ±14 % of the albedo. At 640 px and f ≈ 500 px a
// pixel covers 1 cm at 5 m, so the finest octave gives stereo texture nearby and the coarser ones
// far away.
constexpr float kGrainAmplitude = 0.28f;

// One multiply-xorshift round (cheap: the renderer hashes ~20 lattice points per pixel); the
// inputs are already spread by odd multipliers, so this is enough for value noise.
uint32_t Mix(uint32_t h) {
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  return h;
}

float Smooth(float f) { return f * f * (3.0f - 2.0f * f); }
float Lerp(float a, float b, float f) { return a + (b - a) * f; }
float Clamp01(float x) { return std::clamp(x, 0.0f, 1.0f); }

Eigen::Vector3f ToVector(const cv::Vec3b& c) { return {float(c[0]), float(c[1]), float(c[2])}; }

Eigen::Vector3f Mixed(const Material& m, float f) {
  return ToVector(m.base_bgr) + (ToVector(m.accent_bgr) - ToVector(m.base_bgr)) * f;
}

float Blotches(float n1, float n2) { return Clamp01((0.65f * n1 + 0.35f * n2 - 0.35f) / 0.3f); }

#if defined(__SSE4_1__)
// ValueNoise2 of up to four points at once, one per lane (GCC vector extensions). The operations
// are ValueNoise2's, lane by lane in the same order, so every lane gives the same bits as the
// scalar function (the compiler contracts a + (b − a)·f to the same fused multiply-add).
typedef float Float4 __attribute__((vector_size(16)));
typedef int32_t Int4 __attribute__((vector_size(16)));
typedef uint32_t Uint4 __attribute__((vector_size(16)));

Uint4 Mix4(Uint4 h) {
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  return h;
}
Float4 PointHash4(Int4 x, Uint4 row_hash) {
  const Uint4 bits = Mix4(__builtin_convertvector(x, Uint4) * 0x9E3779B1u ^ row_hash);
  const Int4 top = __builtin_convertvector(bits >> 8, Int4);  // < 2²⁴: exact as a float
  return __builtin_convertvector(top, Float4) * (1.0f / 16777216.0f);
}
Float4 Smooth4(Float4 f) { return f * f * (3.0f - 2.0f * f); }
Float4 Lerp4(Float4 a, Float4 b, Float4 f) { return a + (b - a) * f; }

Float4 ValueNoise2x4(Float4 x, Float4 y, Uint4 salt) {
  const auto fx = reinterpret_cast<Float4>(_mm_floor_ps(reinterpret_cast<__m128>(x)));
  const auto fy = reinterpret_cast<Float4>(_mm_floor_ps(reinterpret_cast<__m128>(y)));
  const Int4 ix = __builtin_convertvector(fx, Int4), iy = __builtin_convertvector(fy, Int4);
  const Float4 sx = Smooth4(x - fx), sy = Smooth4(y - fy);
  const Uint4 salt_bits = salt * 0xC2B2AE3Du;
  const Uint4 row0 = Mix4(__builtin_convertvector(iy, Uint4) * 0x85EBCA77u ^ salt_bits);
  const Uint4 row1 = Mix4(__builtin_convertvector(iy + 1, Uint4) * 0x85EBCA77u ^ salt_bits);
  return Lerp4(Lerp4(PointHash4(ix, row0), PointHash4(ix + 1, row0), sx),
               Lerp4(PointHash4(ix, row1), PointHash4(ix + 1, row1), sx), sy);
}
#endif

// Two ValueNoise2 values (the patterns' octaves) in one go where SIMD is available.
void ValueNoise2Pair(float x0, float y0, uint32_t salt0, float x1, float y1, uint32_t salt1,
                     float* n0, float* n1) {
#if defined(__SSE4_1__)
  const Float4 n = ValueNoise2x4(Float4{x0, x1, 0.0f, 0.0f}, Float4{y0, y1, 0.0f, 0.0f},
                                 Uint4{salt0, salt1, 0u, 0u});
  *n0 = n[0];
  *n1 = n[1];
#else
  *n0 = ValueNoise2(x0, y0, salt0);
  *n1 = ValueNoise2(x1, y1, salt1);
#endif
}

// ValueNoise3 at q (salt) and at 3q (salt + 1): the leaves' two octaves, four 2D lookups.
void LeavesNoise(const Eigen::Vector3f& q, uint32_t salt, float* n0, float* n1) {
  const Eigen::Vector3f q3 = 3 * q;
#if defined(__SSE4_1__)
  const float fz0 = std::floor(q.z()), fz1 = std::floor(q3.z());
  const auto iz0 = static_cast<uint32_t>(static_cast<int32_t>(fz0));
  const auto iz1 = static_cast<uint32_t>(static_cast<int32_t>(fz1));
  const Float4 n =
      ValueNoise2x4(Float4{q.x(), q.x(), q3.x(), q3.x()}, Float4{q.y(), q.y(), q3.y(), q3.y()},
                    Uint4{salt ^ Mix(iz0 + 0x51u), salt ^ Mix(iz0 + 0x52u),
                          (salt + 1) ^ Mix(iz1 + 0x51u), (salt + 1) ^ Mix(iz1 + 0x52u)});
  *n0 = Lerp(n[0], n[1], Smooth(q.z() - fz0));
  *n1 = Lerp(n[2], n[3], Smooth(q3.z() - fz1));
#else
  *n0 = ValueNoise3(q.x(), q.y(), q.z(), salt);
  *n1 = ValueNoise3(q3.x(), q3.y(), q3.z(), salt + 1);
#endif
}

float Grain(const TexturePoint& x) {
  const uint32_t salt = x.salt * 3u + 101u;
#if defined(__SSE4_1__)
  // The three octaves in three lanes (the fourth is unused): the renderer's hottest function.
  const Float4 n = ValueNoise2x4(Float4{x.s * 83.0f, x.s * 22.0f, x.s * 6.5f, 0.0f},
                                 Float4{x.t * 83.0f, x.t * 22.0f, x.t * 6.5f, 0.0f},
                                 Uint4{salt, salt + 1, salt + 2, 0u});
  const float g = 0.45f * n[0] + 0.35f * n[1] + 0.20f * n[2];
#else
  const float g = 0.45f * ValueNoise2(x.s * 83.0f, x.t * 83.0f, salt) +
                  0.35f * ValueNoise2(x.s * 22.0f, x.t * 22.0f, salt + 1) +
                  0.20f * ValueNoise2(x.s * 6.5f, x.t * 6.5f, salt + 2);
#endif
  return 1.0f + kGrainAmplitude * (g - 0.5f);
}

float Frac(float x) { return x - std::floor(x); }

// Windows of a facade: returns true and sets *out when (s, t) is on a window (frame or glass).
bool Window(const Material& m, const TexturePoint& x, Eigen::Vector3f* out) {
  if (!x.vertical || m.window_bay_m <= 0 || m.storey_m <= 0) return false;
  const float bays = std::floor(x.face_width / m.window_bay_m);
  if (bays < 1) return false;
  const float margin = 0.5f * (x.face_width - bays * m.window_bay_m);
  const float sb = x.s - margin;
  const float bay = std::floor(sb / m.window_bay_m);
  if (bay < 0 || bay >= bays) return false;
  const float storey = std::floor(x.t / m.storey_m);
  if (storey < 1 || (storey + 1) * m.storey_m > x.face_height - 0.4f) return false;
  const float lx = sb - (bay + 0.5f) * m.window_bay_m;
  const float ly = x.t - storey * m.storey_m;
  const float half_w = 0.28f * m.window_bay_m, y0 = 0.3f * m.storey_m, y1 = 0.82f * m.storey_m;
  if (std::abs(lx) > half_w || ly < y0 || ly > y1) return false;
  constexpr float kFrame = 0.07f;
  const bool frame = std::abs(lx) > half_w - kFrame || ly < y0 + kFrame || ly > y1 - kFrame ||
                     std::abs(lx) < 0.5f * kFrame ||
                     std::abs(ly - 0.62f * m.storey_m) < 0.5f * kFrame;
  if (frame) {
    *out = Eigen::Vector3f(222, 226, 228);
    return true;
  }
  // Glass: dark, a gradient of reflected sky, and a per-window tone (curtains, lit rooms).
  const float tone = LatticeHash(int32_t(bay), int32_t(storey), x.salt + 7u);
  const float sky = Clamp01((ly - y0) / (y1 - y0));
  const Eigen::Vector3f dark(70, 58, 48), light(150, 128, 110), warm(90, 150, 190);
  *out = dark + (light - dark) * (0.6f * sky) + (warm - dark) * (tone > 0.8f ? 0.5f : 0.0f);
  *out *= 0.85f + 0.3f * ValueNoise2(x.s * 12.0f, x.t * 12.0f, x.salt + 9u);
  return true;
}

}  // namespace

namespace {
// LatticeHash in two halves: the row's hash (shared by the lattice points of one row) and the
// point's.
uint32_t RowHash(int32_t y, uint32_t salt) {
  return Mix(static_cast<uint32_t>(y) * 0x85EBCA77u ^ salt * 0xC2B2AE3Du);
}
uint32_t PointBits(int32_t x, uint32_t row_hash) {
  return Mix(static_cast<uint32_t>(x) * 0x9E3779B1u ^ row_hash);
}
float PointHash(int32_t x, uint32_t row_hash) {
  return static_cast<float>(PointBits(x, row_hash) >> 8) * (1.0f / 16777216.0f);
}
}  // namespace

uint32_t LatticeBits(int32_t x, int32_t y, uint32_t salt) { return PointBits(x, RowHash(y, salt)); }

float LatticeHash(int32_t x, int32_t y, uint32_t salt) { return PointHash(x, RowHash(y, salt)); }

float ValueNoise2(float x, float y, uint32_t salt) {
  const float fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<int32_t>(fx), iy = static_cast<int32_t>(fy);
  const float sx = Smooth(x - fx), sy = Smooth(y - fy);
  const uint32_t row0 = RowHash(iy, salt), row1 = RowHash(iy + 1, salt);
  return Lerp(Lerp(PointHash(ix, row0), PointHash(ix + 1, row0), sx),
              Lerp(PointHash(ix, row1), PointHash(ix + 1, row1), sx), sy);
}

float ValueNoise3(float x, float y, float z, uint32_t salt) {
  const float fz = std::floor(z);
  const auto iz = static_cast<uint32_t>(static_cast<int32_t>(fz));
  const float sz = Smooth(z - fz);
  return Lerp(ValueNoise2(x, y, salt ^ Mix(iz + 0x51u)), ValueNoise2(x, y, salt ^ Mix(iz + 0x52u)),
              sz);
}

Eigen::Vector3f MaterialAlbedo(const Material& m, const TexturePoint& x) {
  Eigen::Vector3f albedo;
  if (Window(m, x, &albedo)) return albedo * Grain(x);
  const float inv = 1.0f / std::max(m.scale_m, 1e-3f);
  switch (m.pattern) {
    case Pattern::kPlain:
      albedo = ToVector(m.base_bgr);
      break;
    case Pattern::kNoise: {
      float n0, n1;
      ValueNoise2Pair(x.s * inv, x.t * inv, x.salt, 2 * x.s * inv, 2 * x.t * inv, x.salt + 1, &n0,
                      &n1);
      albedo = Mixed(m, Blotches(n0, n1));
      break;
    }
    case Pattern::kRoad: {
      float speckle, patches;
      ValueNoise2Pair(x.s * 30.0f, x.t * 30.0f, x.salt, x.s * 0.8f, x.t * 0.8f, x.salt + 1,
                      &speckle, &patches);
      albedo = Mixed(m, Clamp01(1.6f * speckle - 0.3f));
      albedo *= 0.85f + 0.3f * patches;
      const float across = x.t - 0.5f * x.face_height;  // 0 at centre
      const bool centre_dash = std::abs(across) < 0.06f && Frac(x.s / 6.0f) < 0.5f;
      const bool edge = std::abs(std::abs(across) - (0.5f * x.face_height - 0.35f)) < 0.07f;
      if (centre_dash || edge) albedo = Eigen::Vector3f(218, 222, 224);
      break;
    }
    case Pattern::kZebra: {
      const bool margin =
          x.s < 0.3f || x.s > x.face_width - 0.3f || x.t < 0.3f || x.t > x.face_height - 0.3f;
      const bool stripe = !margin && Frac(x.t * inv * 0.5f) < 0.5f;
      albedo = stripe
                   ? Eigen::Vector3f(225, 228, 230)
                   : Mixed(m, Clamp01(1.6f * ValueNoise2(x.s * 30.0f, x.t * 30.0f, x.salt) - 0.3f));
      break;
    }
    case Pattern::kPavingSlabs: {
      const float u = x.s * inv, v = x.t * inv;
      const float joint = 0.012f * inv;
      if (Frac(u) < joint || Frac(v) < joint) {
        albedo = ToVector(m.base_bgr) * 0.55f;
      } else {
        const float tone = LatticeHash(int32_t(std::floor(u)), int32_t(std::floor(v)), x.salt);
        albedo = Mixed(m, tone) * (0.9f + 0.2f * ValueNoise2(u * 4, v * 4, x.salt + 1));
      }
      break;
    }
    case Pattern::kBrick: {
      const float row = std::floor(x.t / 0.075f);
      const float offset = (int32_t(row) & 1) ? 0.125f : 0.0f;
      const float col = std::floor((x.s + offset) / 0.25f);
      const float fu = Frac((x.s + offset) / 0.25f), fv = Frac(x.t / 0.075f);
      if (fu < 0.04f || fv < 0.13f) {
        albedo = ToVector(m.accent_bgr);
      } else {
        albedo = ToVector(m.base_bgr) *
                 (0.78f + 0.44f * LatticeHash(int32_t(col), int32_t(row), x.salt));
      }
      break;
    }
    case Pattern::kBark: {
      float n0, n1;
      ValueNoise2Pair(x.s * 30.0f, x.t * 2.5f, x.salt, x.s * 90.0f, x.t * 8.0f, x.salt + 1, &n0,
                      &n1);
      albedo = Mixed(m, n0 * 0.7f + n1 * 0.3f);
      break;
    }
    case Pattern::kLeaves: {
      float n0, n1;
      LeavesNoise(x.p_P * inv, x.salt, &n0, &n1);
      albedo = Mixed(m, Blotches(n0, n1));
      break;
    }
    case Pattern::kGlass: {
      const float sky = x.face_height > 0 ? Clamp01(x.t / x.face_height) : 0.5f;
      albedo = Mixed(m, sky) * (0.92f + 0.16f * ValueNoise2(x.s * 4, x.t * 4, x.salt));
      break;
    }
    case Pattern::kGrass: {
      float n0, n1;
      ValueNoise2Pair(x.s * inv, x.t * inv, x.salt, x.s * 50.0f, x.t * 50.0f, x.salt + 1, &n0, &n1);
      albedo = Mixed(m, 0.6f * n0 + 0.4f * n1);
      break;
    }
    case Pattern::kChecker: {
      const int32_t square =
          static_cast<int32_t>(std::floor(x.s * inv)) + static_cast<int32_t>(std::floor(x.t * inv));
      albedo = ToVector((square & 1) != 0 ? m.accent_bgr : m.base_bgr);
      break;
    }
    case Pattern::kStripes: {
      const int32_t stripe = static_cast<int32_t>(std::floor(x.s * inv));
      albedo = ToVector((stripe & 1) != 0 ? m.accent_bgr : m.base_bgr);
      break;
    }
  }
  return m.grain ? Eigen::Vector3f(albedo * Grain(x)) : albedo;
}

}  // namespace paintbrush::client::sim
