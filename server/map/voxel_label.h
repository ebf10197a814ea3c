// The label layer's plain types: voxel keys, class ids, where a label came from, and the rule that
// decides which of two labels a voxel keeps. The map's label grid stores them; the semantic side
// (server/semantics/, which re-exports them) computes them. Header only, no OpenVDB.
#pragma once

#include <compare>
#include <cstddef>
#include <cstdint>

namespace paintbrush::map {

// Integer coordinates of a voxel. The map's own voxels are cell-centred (centre = key × voxel
// size); semantics::VoxelKeyAt floors instead (see there).
struct VoxelKey {
  int32_t x = 0, y = 0, z = 0;
  friend auto operator<=>(const VoxelKey&, const VoxelKey&) = default;
};

struct VoxelKeyHash {
  size_t operator()(const VoxelKey& k) const {
    // Large odd multipliers (as in Teschner et al.'s spatial hash), mixed into 64 bits.
    const uint64_t h = static_cast<uint64_t>(static_cast<uint32_t>(k.x)) * 73856093ULL ^
                       static_cast<uint64_t>(static_cast<uint32_t>(k.y)) * 19349669ULL ^
                       static_cast<uint64_t>(static_cast<uint32_t>(k.z)) * 83492791ULL;
    return static_cast<size_t>(h * 0x9E3779B97F4A7C15ULL >> 16);
  }
};

// Class ids are dense from 1 in creation order and never reused; 0 means "no class".
using ClassId = uint16_t;
inline constexpr ClassId kNoClass = 0;

// Where a voxel's label came from.
enum class Provenance : uint8_t {
  kNone = 0,        // unlabelled
  kUser = 1,        // painted by a user (a stroke, or a correction)
  kPropagated = 2,  // spread from user labels by the CRF
  kPredicted = 3,   // the forest (and CRF) on a voxel no user touched
};

struct VoxelLabel {
  ClassId class_id = kNoClass;
  Provenance provenance = Provenance::kNone;
  friend bool operator==(const VoxelLabel&, const VoxelLabel&) = default;
};

// The rule that keeps always-on learning from drifting: a user label is replaced only by another
// user label (a correction); propagated and predicted labels replace each other freely but never a
// user label. A kNone label never replaces anything.
inline bool IncomingLabelWins(const VoxelLabel& current, const VoxelLabel& incoming) {
  if (incoming.provenance == Provenance::kNone || incoming.class_id == kNoClass) return false;
  if (current.provenance == Provenance::kUser) return incoming.provenance == Provenance::kUser;
  return true;
}

// Counts of labelled voxels by provenance (index = Provenance value).
struct LabelCounts {
  uint64_t by_provenance[4] = {0, 0, 0, 0};
  uint64_t labelled() const { return by_provenance[1] + by_provenance[2] + by_provenance[3]; }
};

}  // namespace paintbrush::map
