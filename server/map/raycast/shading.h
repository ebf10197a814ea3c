// Internal to server/map/raycast: shading of a rendered view, a row at a time once the row and
// its neighbours are final. The Lambertian shade comes from normals of the depth image (no field
// samples), the colour from the voxel nearest each pixel's point, looked up once per run of pixels
// in one voxel. The colour lookup is the caller's (it reads the colour grid), so that this part
// needs no OpenVDB.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"

namespace paintbrush::map::raycast {

// Lambertian shade of each pixel of a row of the depth image: 0.25 + 0.75 |cos| between the
// normal and the viewing ray, 0.6 where no normal is found, 0.25 where it degenerates. The
// normal crosses the tangents to the next pixel along the row and down the column (else the
// previous one) on the same surface (within a voxel or two of depth). `d`, `d_up` and `d_down`
// are the row and its neighbours, readable at [-1, width] (0: no surface); `x_per_z` likewise;
// y, y_up and y_down are the rows' y / z. Branch free, so that it runs on vector lanes.
void ShadeRow(const float* d, const float* d_up, const float* d_down, int width,
              const float* x_per_z, float y, float y_up, float y_down, float voxel, float* shade);

// Shades the rows of one view. Thread safe for disjoint rows (const; each call has its own
// scratch).
class ViewShader {
 public:
  // `depth_m` (CV_32FC1) is read and `shaded_bgr` (CV_8UC3) written, both of the camera's size.
  ViewShader(const PinholeCamera& cam, const Eigen::Isometry3f& T_W_C, float voxel,
             const cv::Mat& depth_m, cv::Mat* shaded_bgr);

  // Shades rows [v_begin, v_end) and sets row_hits[v] to the number of pixels with a surface in
  // row v. colour_at(x, y, z) is the (B, G, R) colour of voxel (x, y, z), in [0, 255]^3.
  template <typename ColourAt>
  void ShadeRows(int v_begin, int v_end, const ColourAt& colour_at, size_t* row_hits) const;

 private:
  // Per-call buffers of ShadeRows().
  struct RowScratch {
    explicit RowScratch(int width)
        : padded(3 * (width + 2), 0.0f), shades(width), voxels(3 * width) {}
    // Depths of the row and the rows above and below, with a miss either side of each row and in
    // place of the rows beyond the image border.
    std::vector<float> padded;
    std::vector<float> shades;  // of the row's pixels
    std::vector<int> voxels;    // x, then y, then z of the voxel nearest each pixel's point
    const float* depth() const { return padded.data() + 1; }
  };

  // Fills the scratch for row v: its depths and its neighbours', its shades, and the voxel
  // nearest each of its pixels' points.
  void ShadeGeometry(int v, RowScratch* s) const;

  const int width_, height_;
  const float voxel_;
  const cv::Mat& depth_m_;
  cv::Mat* const shaded_bgr_;
  // Camera-frame x / z of each column (one more either side) and y / z of each row: points
  // without divisions.
  std::vector<float> x_per_z_, y_per_z_;
  // World point per voxel of camera point (x, y, z): rows of R_W_C, then t_W_C, over the voxel.
  float r_[12];
};

template <typename ColourAt>
void ViewShader::ShadeRows(int v_begin, int v_end, const ColourAt& colour_at,
                           size_t* row_hits) const {
  // A copy: the loops' stores could alias the member, which would be reread each pixel.
  const int width = width_;
  RowScratch s(width);
  const int* voxel_x = s.voxels.data();
  const int* voxel_y = voxel_x + width;
  const int* voxel_z = voxel_y + width;
  for (int v = v_begin; v < v_end; ++v) {
    ShadeGeometry(v, &s);
    const float* d = s.depth();
    // A voxel spans several pixels: its colour is looked up once for a run of them.
    cv::Vec3b* out = shaded_bgr_->ptr<cv::Vec3b>(v);
    int last_x = std::numeric_limits<int>::max(), last_y = last_x, last_z = last_x;
    Eigen::Vector3f bgr = Eigen::Vector3f::Zero();
    size_t row_hit_count = 0;
    for (int u = 0; u < width; ++u) {
      if (d[u] <= 0.0f) {
        out[u] = cv::Vec3b(0, 0, 0);
        continue;
      }
      ++row_hit_count;
      if (voxel_x[u] != last_x || voxel_y[u] != last_y || voxel_z[u] != last_z) {
        last_x = voxel_x[u], last_y = voxel_y[u], last_z = voxel_z[u];
        bgr = colour_at(last_x, last_y, last_z);
      }
      for (int c = 0; c < 3; ++c) {
        out[u][c] = static_cast<uint8_t>(std::min(255.0f, bgr[c] * s.shades[u] + 0.5f));
      }
    }
    row_hits[v] = row_hit_count;
  }
}

}  // namespace paintbrush::map::raycast
