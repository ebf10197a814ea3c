// The street world (the Semantic Paintbrush's outdoor setting), built from a seed: a straight
// road along x with lane markings and two zebra crossings, pavements with kerbs on both sides,
// rows of buildings (brick or plaster facades with windows, doors), trees, bins, lamp posts, a
// bus stop, parked cars, grass beyond and the sky. One plain white wall and one sunlit
// (over-exposed) facade near the walk are the places where stereo is expected to fail; their
// pixels carry HardMaskBit ground truth.
//
// Layout (metres): road |y| ≤ 3.5 (top at z = 0) for x ∈ [−75, 75]; kerbs 3.5 ≤ |y| ≤ 3.65 and
// pavements 3.65 ≤ |y| ≤ 8 with tops at z = kPavementHeightM; facades at |y| = 8 for
// x ∈ [−70, 70]; crossings centred at x = ±kCrossingX. Street furniture stands in the strip
// 3.8 ≤ |y| ≤ 4.9 and cars park at |y| ≈ 2.5, so the walkway at |y| = kWalkY stays clear.
#pragma once

#include <cstdint>

#include "client/sim/world.h"

namespace paintbrush::client::sim {

// Class ids of the street world (and the office world shares the first one).
enum StreetClass : uint8_t {
  kBackground = 0,
  kBuilding = 1,
  kRoad = 2,
  kPavement = 3,
  kTree = 4,
  kBin = 5,
  kCrossing = 6,
  kBusStop = 7,
  kCar = 8,
  kLampPost = 9,
};

struct StreetLayout {
  static constexpr double kRoadHalfWidthM = 3.5;
  static constexpr double kKerbWidthM = 0.15;
  static constexpr double kPavementHeightM = 0.12;
  static constexpr double kFacadeY = 8.0;
  static constexpr double kCrossingX = 40.0;
  static constexpr double kCrossingHalfLengthM = 2.0;  // along x
  static constexpr double kWalkY = 6.2;                // centre of the walkway on each side
};

// The class table of the street world.
std::vector<ClassInfo> StreetClasses();

// The street of `seed` (building widths, heights and materials, positions of trees, bins, lamps,
// cars and the bus stop, which facade is sunlit). Deterministic in `seed`. Every WorldObject is
// one tree, bin, lamp post, car, bus stop or building facade.
World BuildStreetWorld(uint32_t seed);

}  // namespace paintbrush::client::sim
