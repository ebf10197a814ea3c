#include "client/viewer/mesh_output.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "server/mesh/draco_block.h"

namespace paintbrush::viewer {
namespace {

Status WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) return {StatusCode::kInternal, "cannot write " + path};
  return Status::Ok();
}

template <typename T>
void Append(std::string* out, const T& value) {
  const size_t at = out->size();
  out->resize(at + sizeof(T));
  std::memcpy(out->data() + at, &value, sizeof(T));
}

// Rasterises the faces given their image positions (x, y in pixels, z the depth to keep the
// nearest) into a z-buffered BGR image, shaded by each face's facing towards `view_dir`.
cv::Mat Rasterise(const mesh::BlockMesh& mesh, const std::vector<Eigen::Vector3f>& image,
                  const std::vector<Eigen::Vector3f>& view_dir, int width, int height) {
  cv::Mat bgr(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::Mat depth(height, width, CV_32FC1, cv::Scalar(std::numeric_limits<float>::infinity()));
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f &a = image[f[0]], &b = image[f[1]], &c = image[f[2]];
    if (!(a.z() > 0 && b.z() > 0 && c.z() > 0)) continue;
    const float area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (std::abs(area) < 1e-12f) continue;
    const Eigen::Vector3f& p0 = mesh.positions_W[f[0]];
    const Eigen::Vector3f n = (mesh.positions_W[f[1]] - p0).cross(mesh.positions_W[f[2]] - p0);
    const float shade = 0.3f + 0.7f * std::abs(n.normalized().dot(view_dir[f[0]]));  // two-sided
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({a.x(), b.x(), c.x()}))));
    const int x1 =
        std::min(width - 1, static_cast<int>(std::ceil(std::max({a.x(), b.x(), c.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::floor(std::min({a.y(), b.y(), c.y()}))));
    const int y1 =
        std::min(height - 1, static_cast<int>(std::ceil(std::max({a.y(), b.y(), c.y()}))));
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        const float px = x + 0.5f, py = y + 0.5f;
        const float w0 = ((b.x() - px) * (c.y() - py) - (b.y() - py) * (c.x() - px)) / area;
        const float w1 = ((c.x() - px) * (a.y() - py) - (c.y() - py) * (a.x() - px)) / area;
        const float w2 = 1 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const float z = w0 * a.z() + w1 * b.z() + w2 * c.z();
        if (z >= depth.at<float>(y, x)) continue;
        depth.at<float>(y, x) = z;
        const auto& rgb = mesh.rgb[f[w0 >= w1 && w0 >= w2 ? 0 : (w1 >= w2 ? 1 : 2)]];
        bgr.at<cv::Vec3b>(y, x) =
            cv::Vec3b(static_cast<uint8_t>(rgb[2] * shade), static_cast<uint8_t>(rgb[1] * shade),
                      static_cast<uint8_t>(rgb[0] * shade));
      }
    }
  }
  return bgr;
}

}  // namespace

Status WritePly(const mesh::BlockMesh& mesh, const std::string& path) {
  std::string out =
      "ply\nformat binary_little_endian 1.0\nelement vertex " +
      std::to_string(mesh.vertex_count()) +
      "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
      "property uchar green\nproperty uchar blue\nproperty ushort class\nelement face " +
      std::to_string(mesh.face_count()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  for (size_t i = 0; i < mesh.vertex_count(); ++i) {
    for (int k = 0; k < 3; ++k) Append(&out, mesh.positions_W[i][k]);
    for (int k = 0; k < 3; ++k) Append(&out, mesh.rgb[i][k]);
    Append(&out, mesh.class_id[i]);
  }
  for (const auto& f : mesh.faces) {
    Append(&out, static_cast<uint8_t>(3));
    for (int k = 0; k < 3; ++k) Append(&out, static_cast<int32_t>(f[k]));
  }
  return WriteBytes(path, out);
}

Status WriteDraco(const mesh::BlockMesh& mesh, double voxel_size_m, const std::string& path) {
  if (mesh.empty()) return {StatusCode::kNotFound, "the merged mesh is empty"};
  mesh::BlockBounds bounds{mesh.positions_W[0], mesh.positions_W[0]};
  for (const Eigen::Vector3f& p : mesh.positions_W) {
    bounds.min_W = bounds.min_W.cwiseMin(p);
    bounds.max_W = bounds.max_W.cwiseMax(p);
  }
  Result<std::string> bytes = mesh::EncodeBlockMesh(mesh, bounds, voxel_size_m, {});
  if (!bytes.ok()) return bytes.status();
  return WriteBytes(path, *bytes);
}

cv::Mat RenderPerspective(const mesh::BlockMesh& mesh, const PinholeCamera& camera,
                          const Eigen::Isometry3d& T_W_C) {
  const Eigen::Isometry3f T_C_W = T_W_C.inverse().cast<float>();
  const Eigen::Vector3f eye = T_W_C.translation().cast<float>();
  std::vector<Eigen::Vector3f> image(mesh.vertex_count()), view(mesh.vertex_count());
  for (size_t i = 0; i < mesh.vertex_count(); ++i) {
    const Eigen::Vector3f p_C = T_C_W * mesh.positions_W[i];
    image[i] = p_C.z() > 1e-3f
                   ? Eigen::Vector3f(static_cast<float>(camera.fx * p_C.x() / p_C.z() + camera.cx),
                                     static_cast<float>(camera.fy * p_C.y() / p_C.z() + camera.cy),
                                     p_C.z())
                   : Eigen::Vector3f(0, 0, -1);
    view[i] = (eye - mesh.positions_W[i]).normalized();
  }
  return Rasterise(mesh, image, view, camera.width, camera.height);
}

cv::Mat RenderTopDown(const mesh::BlockMesh& mesh, int width, int height) {
  if (mesh.empty()) return cv::Mat(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  Eigen::Vector3f lo = mesh.positions_W[0], hi = lo;
  for (const Eigen::Vector3f& p : mesh.positions_W) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const float scale =
      std::min(width / std::max(1e-3f, hi.x() - lo.x()), height / std::max(1e-3f, hi.y() - lo.y()));
  std::vector<Eigen::Vector3f> image(mesh.vertex_count());
  const std::vector<Eigen::Vector3f> view(mesh.vertex_count(), Eigen::Vector3f::UnitZ());
  for (size_t i = 0; i < mesh.vertex_count(); ++i) {
    const Eigen::Vector3f& p = mesh.positions_W[i];
    image[i] =
        Eigen::Vector3f((p.x() - lo.x()) * scale, (hi.y() - p.y()) * scale, hi.z() - p.z() + 1.0f);
  }
  return Rasterise(mesh, image, view, width, height);
}

LookAt OverviewLookAt(const mesh::BlockMesh& mesh) {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = lo;
  if (!mesh.empty()) {
    lo = hi = mesh.positions_W[0].cast<double>();
    for (const Eigen::Vector3f& p : mesh.positions_W) {
      lo = lo.cwiseMin(p.cast<double>());
      hi = hi.cwiseMax(p.cast<double>());
    }
  }
  LookAt look;
  look.target_W = (lo + hi) / 2;
  const double size = std::max(1.0, (hi - lo).norm());
  look.eye_W = look.target_W + Eigen::Vector3d(-0.6, -0.6, 0.7).normalized() * size;
  return look;
}

Eigen::Isometry3d PoseOf(const LookAt& look) {
  // Camera axes: z towards the target, x to the right, y down (world z up).
  const Eigen::Vector3d z = (look.target_W - look.eye_W).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear().col(0) = x;
  T_W_C.linear().col(1) = y;
  T_W_C.linear().col(2) = z;
  T_W_C.translation() = look.eye_W;
  return T_W_C;
}

double PngFovYDeg(int width, int height) {
  return 2 * std::atan(height / (2 * PngFocalPx(width))) * 180 / M_PI;
}

}  // namespace paintbrush::viewer
