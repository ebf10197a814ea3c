// libFuzzer target: a dataset folder's manifest.pbtxt (client/datasets/sim_dataset.h and
// lidar_dataset.h, proto text with unknown fields rejected) opened by both readers, which check
// the camera, baseline, depth scale and every pose. The images and scans a manifest names are not
// loaded: a name is a local path and may be anything (a FIFO would block the run).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "client/datasets/lidar_dataset.h"
#include "client/datasets/sim_dataset.h"

namespace {

// A folder per process holding the manifest under test.
const std::string& DatasetDir() {
  static const std::string dir = [] {
    const std::string path =
        "/tmp/paintbrush_fuzz_manifest_" + std::to_string(static_cast<long>(getpid()));
    std::filesystem::create_directories(path);
    return path;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  {
    std::ofstream out(DatasetDir() + "/manifest.pbtxt", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  auto frames = paintbrush::client::sim::SimDatasetReader::Open(DatasetDir());
  if (frames.ok()) (void)(*frames)->camera();
  auto scans = paintbrush::client::sim::LidarDatasetReader::Open(DatasetDir());
  if (scans.ok()) (void)(*scans)->size();
  return 0;
}
