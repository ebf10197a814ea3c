#include "server/map/raycast/shading.h"

#include <cmath>

namespace paintbrush::map::raycast {

void ShadeRow(const float* d, const float* d_up, const float* d_down, int width,
              const float* x_per_z, float y, float y_up, float y_down, float voxel, float* shade) {
  for (int u = 0; u < width; ++u) {
    const float z = d[u], zr = d[u + 1], zl = d[u - 1], zd = d_down[u], zu = d_up[u];
    const float near_depth = 2.0f * voxel + 0.02f * z;
    const bool same_r = (zr > 0.0f) & (std::abs(zr - z) < near_depth);
    const bool same_l = (zl > 0.0f) & (std::abs(zl - z) < near_depth);
    const bool same_d = (zd > 0.0f) & (std::abs(zd - z) < near_depth);
    const bool same_u = (zu > 0.0f) & (std::abs(zu - z) < near_depth);
    const float x = x_per_z[u], x_r = x_per_z[u + 1], x_l = x_per_z[u - 1];
    const float px = x * z, py = y * z;
    const float tux = same_r ? x_r * zr - px : px - x_l * zl;
    const float tuy = same_r ? y * zr - py : py - y * zl;
    const float tuz = same_r ? zr - z : z - zl;
    const float tvx = same_d ? x * zd - px : px - x * zu;
    const float tvy = same_d ? y_down * zd - py : py - y_up * zu;
    const float tvz = same_d ? zd - z : z - zu;
    const float nx = tuy * tvz - tuz * tvy, ny = tuz * tvx - tux * tvz, nz = tux * tvy - tuy * tvx;
    // |cos| with one square root.
    const float norms = (nx * nx + ny * ny + nz * nz) * (px * px + py * py + z * z);
    const float cosine = std::abs(nx * px + ny * py + nz * z) / std::sqrt(norms);
    const float lit = norms > 0.0f ? 0.25f + 0.75f * cosine : 0.25f;
    shade[u] = ((same_r | same_l) & (same_d | same_u)) ? lit : 0.6f;
  }
}

ViewShader::ViewShader(const PinholeCamera& cam, const Eigen::Isometry3f& T_W_C, float voxel,
                       const cv::Mat& depth_m, cv::Mat* shaded_bgr)
    : width_(cam.width),
      height_(cam.height),
      voxel_(voxel),
      depth_m_(depth_m),
      shaded_bgr_(shaded_bgr),
      x_per_z_(cam.width + 2),
      y_per_z_(cam.height) {
  const float fx = static_cast<float>(cam.fx), fy = static_cast<float>(cam.fy);
  const float cx = static_cast<float>(cam.cx), cy = static_cast<float>(cam.cy);
  const float inv_voxel = 1.0f / voxel;
  const Eigen::Matrix3f R_W_C = T_W_C.linear();
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) r_[3 * a + b] = R_W_C(a, b) * inv_voxel;
    r_[9 + a] = T_W_C.translation()[a] * inv_voxel;
  }
  for (int u = -1; u <= width_; ++u) x_per_z_[u + 1] = (u - cx) / fx;
  for (int v = 0; v < height_; ++v) y_per_z_[v] = (v - cy) / fy;
}

void ViewShader::ShadeGeometry(int v, RowScratch* s) const {
  const int width = width_;  // a copy, as in ShadeRows()
  float* d = s->padded.data() + 1;
  float* d_up = d + width + 2;
  float* d_down = d_up + width + 2;
  std::copy_n(depth_m_.ptr<float>(v), width, d);
  if (v > 0) {
    std::copy_n(depth_m_.ptr<float>(v - 1), width, d_up);
  } else {
    std::fill_n(d_up, width, 0.0f);
  }
  if (v + 1 < height_) {
    std::copy_n(depth_m_.ptr<float>(v + 1), width, d_down);
  } else {
    std::fill_n(d_down, width, 0.0f);
  }
  ShadeRow(d, d_up, d_down, width, x_per_z_.data() + 1, y_per_z_[v], v > 0 ? y_per_z_[v - 1] : 0.0f,
           v + 1 < height_ ? y_per_z_[v + 1] : 0.0f, voxel_, s->shades.data());
  // The voxel nearest each pixel's point, on vector lanes (a miss gets the camera's, unread).
  int* voxel_x = s->voxels.data();
  int* voxel_y = voxel_x + width;
  int* voxel_z = voxel_y + width;
  const float y = y_per_z_[v];
  const float* x_per_z = x_per_z_.data();
  const float* r = r_;
  for (int u = 0; u < width; ++u) {
    const float z = d[u], px = x_per_z[u + 1] * z, py = y * z;
    // nearbyint and an exact conversion, which vectorise (lrint's long does not).
    const auto nearest = [&](int a) {
      return static_cast<int>(
          std::nearbyint(r[3 * a] * px + r[3 * a + 1] * py + r[3 * a + 2] * z + r[9 + a]));
    };
    voxel_x[u] = nearest(0);
    voxel_y[u] = nearest(1);
    voxel_z[u] = nearest(2);
  }
}

}  // namespace paintbrush::map::raycast
