// The server's geometric map: a truncated signed distance field with weight and colour, stored in
// OpenVDB grids that share one transform. Fusion of depth + colour frames and raycast rendering.
// OpenVDB stays behind this facade (its headers are included only by server/map/*.cc).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "common/rgbd_frame.h"
#include "common/status.h"

namespace paintbrush::map {

struct TsdfMapOptions {
  double voxel_size_m = 0.04;      // edge of a voxel
  double truncation_voxels = 3.5;  // half-width of the band around the surface, in voxels
  double max_depth_m = 20.0;       // readings beyond are not fused
  double min_depth_m = 0.1;        // readings nearer are not fused
  double max_weight = 64.0;        // running-average weight clamp
  int num_threads = 0;             // worker threads for fusion and raycasting; 0 = all cores

  double truncation_m() const { return voxel_size_m * truncation_voxels; }
  // INVALID_ARGUMENT naming the field when a value is out of its range.
  Status Validate() const;
};

struct RaycastOptions {
  double max_range_m = 20.0;  // farthest depth rendered
  double min_weight = 1.0;    // voxels with less accumulated weight count as unobserved
};

// What one Fuse() call did.
struct FusionSummary {
  size_t leaves_touched = 0;    // leaf nodes (8^3 voxels) in the frame's truncation band
  size_t leaves_allocated = 0;  // of those, newly created
  size_t voxels_updated = 0;
  double allocate_ms = 0;       // finding and creating the band's leaves
  double integrate_ms = 0;      // updating their voxels
};

// How much work one Raycast() did (for benchmarks and tests of the bounds).
struct RaycastWork {
  uint64_t rays_marched = 0;       // pixels whose ray meets the box of a surface brick
  uint64_t march_steps = 0;        // nearest-voxel samples along those rays
  uint64_t trilinear_samples = 0;  // trilinear evaluations placing the crossings
  uint64_t cell_fetches = 0;       // of those, the ones that had to read their 8 voxels
  double bounds_ms = 0;            // CPU time spent on per-pixel depth bounds, all threads
};

// A rendered view of the surface from one pose.
struct RenderedView {
  cv::Mat shaded_bgr;  // CV_8UC3: fused colour (or grey) times Lambertian shading; black = no hit
  cv::Mat depth_m;     // CV_32FC1: depth along the optical axis; 0 = no surface
  double hit_fraction = 0;
  RaycastWork work;
};

struct MapStats {
  uint64_t frames_fused = 0;
  uint64_t active_voxels = 0;  // observed voxels (weight > 0)
  uint64_t leaf_nodes = 0;
  uint64_t memory_bytes = 0;   // of the three grids
};

// Thread safety: Fuse(), TakeDirtyLeaves() and destruction need exclusive access; Raycast(),
// Stats(), InterpolateSdf() and the other const methods may run concurrently with each other but
// not with Fuse(). The owner (the map service) enforces this with a reader/writer lock. Fuse() and
// Raycast() use up to options.num_threads workers internally, without data races: fusion changes
// the tree topology on one thread, then updates disjoint leaves in parallel.
class TsdfMap {
 public:
  explicit TsdfMap(const TsdfMapOptions& options);  // options must be valid (Validate())
  ~TsdfMap();
  TsdfMap(const TsdfMap&) = delete;
  TsdfMap& operator=(const TsdfMap&) = delete;

  // Fuses a frame that passed ValidateFrame(). Projective TSDF update of every voxel of the
  // leaves that the frame's truncation band crosses; colour is averaged near the surface.
  FusionSummary Fuse(const RgbdFrame& frame);

  // Renders the zero crossing seen from T_W_C: rays skip space without leaves by whole nodes,
  // march the band, and place the surface by trilinear interpolation of the TSDF.
  RenderedView Raycast(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                       const RaycastOptions& options) const;

  // Trilinearly interpolated signed distance (metres) at a world point; nullopt when any of the
  // eight surrounding voxels is unobserved.
  std::optional<float> InterpolateSdf(const Eigen::Vector3d& p_W) const;
  // Accumulated weight of the voxel nearest p_W (0 when unobserved).
  float WeightAt(const Eigen::Vector3d& p_W) const;
  // Fused colour (B, G, R) of the voxel nearest p_W; nullopt when unobserved.
  std::optional<Eigen::Vector3i> ColourAt(const Eigen::Vector3d& p_W) const;

  // Origins (voxel index coordinates) of leaves changed since the last call, then clears the set.
  std::vector<Eigen::Vector3i> TakeDirtyLeaves();
  size_t DirtyLeafCount() const;

  MapStats Stats() const;
  const TsdfMapOptions& options() const { return options_; }

 private:
  struct Grids;  // OpenVDB grids, defined in vdb_grids.h
  const TsdfMapOptions options_;
  std::unique_ptr<Grids> grids_;
};

}  // namespace paintbrush::map
