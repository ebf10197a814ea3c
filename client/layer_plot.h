// The object layer for people: a table of its objects, and a top-down picture of the simulated
// office with the layer drawn over the office's ground truth (the office demo's output).
#pragma once

#include <cstdint>
#include <string>

#include "common/status.h"
#include "proto/objects.pb.h"

namespace paintbrush::client {

// One line per object (id, class, position, confidence, hits, velocity, state), sorted by class
// then position, after a header line with the counts per class.
std::string LayerTable(const proto::ObjectLayer& layer);

// Writes a PNG (top down, 40 px per metre, x to the right, y up) of the office of `seed`: walls
// and tables in grey, the truth's doors (opening centres), chairs and people (at time 0) as rings
// in their class colour darkened, and the layer's objects as filled discs in their marker colours
// (people with their velocity as an arrow of one second). INTERNAL when
// the file cannot be written.
Status PlotOfficeLayer(uint32_t seed, const proto::ObjectLayer& layer, const std::string& path);

}  // namespace paintbrush::client
