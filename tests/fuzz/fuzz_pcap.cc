// libFuzzer target: a VLP-16 pcap capture (client/datasets/velodyne_pcap.h) read to its end, packet
// by packet and scan by scan, plus the input's head as a bare data and position payload. Nothing
// may crash, hang, or read past the file; errors are statuses.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <span>
#include <string>

#include "client/datasets/velodyne_pcap.h"

namespace {

// Where the capture is written for the reader, which takes a path: one file per process.
const std::string& CapturePath() {
  static const std::string path =
      "/tmp/paintbrush_fuzz_pcap_" + std::to_string(static_cast<long>(getpid())) + ".pcap";
  return path;
}

// Calls `next` until the clean end (an empty optional) or a sticky error (broken framing: the
// same error twice in a row). An input of at most 64 kB holds far fewer records than kMaxCalls:
// reaching it means the reader stopped advancing, which is a hang.
template <typename Next>
void Drain(Next next) {
  constexpr int kMaxCalls = 100000;
  std::string last_error;
  for (int calls = 0; calls < kMaxCalls; ++calls) {
    auto got = next();
    if (got.ok() && !got->has_value()) return;
    const std::string error = got.ok() ? "" : got.status().message();
    if (!error.empty() && error == last_error) return;
    last_error = error;
  }
  __builtin_trap();
}

// Every packet, then (reopened) every scan.
void ReadAll(const paintbrush::client::VelodynePcapOptions& options) {
  auto packets = paintbrush::client::VelodynePcapReader::Open(CapturePath(), options);
  if (!packets.ok()) return;
  Drain([&] { return packets->NextPacket(); });
  auto scans = paintbrush::client::VelodynePcapReader::Open(CapturePath(), options);
  if (!scans.ok()) __builtin_trap();  // it opened a moment ago
  Drain([&] { return scans->NextScan(); });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // A dozen records are enough to reach every path; longer inputs only slow the run down.
  size = std::min<size_t>(size, 16384);
  const std::span<const uint8_t> bytes(data, size);
  (void)paintbrush::client::DecodeVlp16DataPayload(bytes.first(std::min<size_t>(size, 1206)), 0);
  (void)paintbrush::client::DecodeVlp16PositionPayload(bytes.first(std::min<size_t>(size, 512)));
  {
    std::ofstream out(CapturePath(), std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  paintbrush::client::VelodynePcapOptions options;
  options.keep_no_returns = size % 2 == 1;
  ReadAll(options);
  return 0;
}
