// Procedural textures of the simulator's materials: albedo of a surface point from its face
// coordinates, without images or state. Fast hash-based value noise (the renderer evaluates a few
// octaves per pixel); the same inputs give the same output on every run.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "client/sim/world.h"

namespace paintbrush::client::sim {

// Where on a face a point lies. s, t in metres from the face's corner; for vertical faces of boxes
// t is the height above the face's bottom edge and `vertical` is true (windows go there only).
struct TexturePoint {
  float s = 0, t = 0;
  float face_width = 0, face_height = 0;  // extents of the face along s and t (0: unbounded)
  Eigen::Vector3f p_P = Eigen::Vector3f::Zero();  // the point in the primitive's frame (3D noise)
  bool vertical = false;
  uint32_t salt = 0;  // separates faces and primitives
};

// Value noise in [0, 1] on a unit lattice. Thread safe (pure functions).
float ValueNoise2(float x, float y, uint32_t salt);
float ValueNoise3(float x, float y, float z, uint32_t salt);
// Hash of a lattice point to [0, 1), and its 32 raw bits.
float LatticeHash(int32_t x, int32_t y, uint32_t salt);
uint32_t LatticeBits(int32_t x, int32_t y, uint32_t salt);

// Albedo (B, G, R in 0–255) of material `m` at `x`, grain included. Thread safe.
Eigen::Vector3f MaterialAlbedo(const Material& m, const TexturePoint& x);

}  // namespace paintbrush::client::sim
