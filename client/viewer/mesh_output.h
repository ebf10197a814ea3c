// What a viewer makes of its merged mesh: a binary PLY, one Draco file of the whole map, and
// PNG renders (top-down orthographic and perspective) by a small z-buffered rasteriser.
#pragma once

#include <string>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"
#include "common/status.h"
#include "server/mesh/block_mesh.h"

namespace paintbrush::viewer {

// Binary little-endian PLY with x y z, red green blue and class per vertex. INTERNAL when the
// file cannot be written.
Status WritePly(const mesh::BlockMesh& mesh, const std::string& path);
// The whole mesh as one Draco file (positions within a quarter of `voxel_size_m`).
Status WriteDraco(const mesh::BlockMesh& mesh, double voxel_size_m, const std::string& path);

// Renders the mesh (vertex colour times a Lambertian term from a light at the camera) seen by a
// pinhole camera at T_W_C; black where no face is.
cv::Mat RenderPerspective(const mesh::BlockMesh& mesh, const PinholeCamera& camera,
                          const Eigen::Isometry3d& T_W_C);
// Renders the mesh from above (world z up) orthographically over its x-y extent, north up.
cv::Mat RenderTopDown(const mesh::BlockMesh& mesh, int width, int height);
// A camera placed at eye_W looking at target_W (world z up).
struct LookAt {
  Eigen::Vector3d eye_W = Eigen::Vector3d(-5, -5, 5);
  Eigen::Vector3d target_W = Eigen::Vector3d::Zero();
};
// Frames the whole mesh from above one corner, looking at its centre.
LookAt OverviewLookAt(const mesh::BlockMesh& mesh);
// The pose T_W_C of a look-at camera (x right, y down, z forward; the image's up is world up).
Eigen::Isometry3d PoseOf(const LookAt& look);
// Vertical field of view of the viewer's perspective PNGs (focal length 0.8 × width), degrees.
double PngFovYDeg(int width, int height);
inline double PngFocalPx(int width) { return 0.8 * width; }

}  // namespace paintbrush::viewer
