#include "server/map_colour_source.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace paintbrush {

bool MapColourSource::ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const {
  bool found = false;
  map_.ColoursAt(std::span(&p_W, 1), trilinear_, rgb, &found);
  return found;
}

void MapColourSource::ColoursAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* rgb,
                                bool* found) const {
  map_.ColoursAt(points_W, trilinear_, rgb, found);
}

void MapColourSource::LabsAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* lab,
                             bool* found) const {
  if (trilinear_) {
    SurfaceColourSource::LabsAt(points_W, lab, found);
    return;
  }
  constexpr size_t kMemo = size_t{1} << 14;
  struct Memo {
    std::array<int32_t, kMemo> packed;
    std::array<Eigen::Vector3f, kMemo> lab;
    Memo() { packed.fill(-1); }  // no colour packs to -1 (0x00RRGGBB)
  };
  thread_local Memo memo;
  thread_local std::vector<int32_t> packed;  // the thread's, reused across patches
  packed.resize(points_W.size());
  map_.PackedColoursAt(points_W, packed.data(), found);
  for (size_t i = 0; i < points_W.size(); ++i) {
    if (!found[i]) continue;
    const size_t slot = (static_cast<uint32_t>(packed[i]) * 2654435761u >> 18) & (kMemo - 1);
    if (memo.packed[slot] != packed[i]) {
      memo.packed[slot] = packed[i];
      const Eigen::Vector3f rgb((packed[i] >> 16) & 0xff, (packed[i] >> 8) & 0xff,
                                packed[i] & 0xff);
      memo.lab[slot] = semantics::RgbToLab(rgb / 255.0f);
    }
    lab[i] = memo.lab[slot];
  }
}

}  // namespace paintbrush
