// A small street rig dataset written for the replay tests (datasets and sources): seed 4 at
// 320x240, the given frames, with the simulator kept to render them live for comparison.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "client/datasets/sim_dataset.h"
#include "client/sim/street_simulator.h"

namespace paintbrush::testing {

struct WrittenSimDataset {
  std::unique_ptr<client::sim::StreetSimulator> sim;
  std::vector<client::sim::SimFrame> frames;  // as written, in `indices` order
};

inline WrittenSimDataset WriteStreetDataset(const std::string& dir,
                                            const std::vector<uint64_t>& indices) {
  WrittenSimDataset out;
  client::sim::StreetSimOptions options;
  options.seed = 4;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 250;
  out.sim = std::move(client::sim::StreetSimulator::Create(options)).value();
  auto writer = client::sim::SimDatasetWriter::Open(dir, "street", options.seed, out.sim->world(),
                                                    out.sim->rig().camera(), options.rig.baseline_m,
                                                    options.rate_hz);
  EXPECT_TRUE(writer.ok()) << writer.status().ToString();
  for (uint64_t i : indices) {
    out.frames.push_back(out.sim->Frame(i));
    EXPECT_TRUE((*writer)->Add(out.frames.back()).ok());
  }
  EXPECT_TRUE((*writer)->Finish().ok());
  return out;
}

}  // namespace paintbrush::testing
