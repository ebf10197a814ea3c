// A test hook of the raycast suites: when the environment variable PAINTBRUSH_BENCH_VIEW_HASHES
// names a file, each suite appends one line per view of its first pass, with the FNV-1a hashes of
// the depth and colour bytes of the view as timed and of the same view with every ray marched.
// Two builds whose files are equal render identical images. Nothing is hashed while timing.
// Header only (see suite.h).
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>

#include <opencv2/core.hpp>

#include "server/map/tsdf_map.h"

namespace paintbrush::bench {

// FNV-1a over every byte of an image's rows.
inline uint64_t HashImage(const cv::Mat& image) {
  uint64_t hash = 14695981039346656037ull;
  const size_t row_bytes = static_cast<size_t>(image.cols) * image.elemSize();
  for (int v = 0; v < image.rows; ++v) {
    const uint8_t* row = image.ptr<uint8_t>(v);
    for (size_t i = 0; i < row_bytes; ++i) hash = (hash ^ row[i]) * 1099511628211ull;
  }
  return hash;
}

// Appends the views' hashes to the file the environment names. NOT thread safe.
class ViewHashLog {
 public:
  // The log of suite `suite`, or null when PAINTBRUSH_BENCH_VIEW_HASHES is unset or unwritable.
  static std::unique_ptr<ViewHashLog> FromEnvironment(const std::string& suite) {
    const char* path = std::getenv("PAINTBRUSH_BENCH_VIEW_HASHES");
    if (path == nullptr || *path == '\0') return nullptr;
    std::FILE* file = std::fopen(path, "a");
    if (file == nullptr) return nullptr;
    return std::unique_ptr<ViewHashLog>(new ViewHashLog(suite, file));
  }
  ~ViewHashLog() { std::fclose(file_); }
  ViewHashLog(const ViewHashLog&) = delete;
  ViewHashLog& operator=(const ViewHashLog&) = delete;

  // One line for view `index`: `view` as timed, then the same pose raycast with every ray marched.
  void Add(int index, const map::TsdfMap& map, const PinholeCamera& camera,
           const Eigen::Isometry3d& T_W_C, const map::RenderedView& view) {
    map::RaycastOptions marched_options;
    marched_options.predict_from_neighbours = false;
    const map::RenderedView marched = map.Raycast(camera, T_W_C, marched_options);
    std::fprintf(file_, "%s %d predicted %016llx %016llx marched %016llx %016llx\n", suite_.c_str(),
                 index, static_cast<unsigned long long>(HashImage(view.depth_m)),
                 static_cast<unsigned long long>(HashImage(view.shaded_bgr)),
                 static_cast<unsigned long long>(HashImage(marched.depth_m)),
                 static_cast<unsigned long long>(HashImage(marched.shaded_bgr)));
  }

 private:
  ViewHashLog(std::string suite, std::FILE* file) : suite_(std::move(suite)), file_(file) {}
  const std::string suite_;
  std::FILE* const file_;
};

}  // namespace paintbrush::bench
