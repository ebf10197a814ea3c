// Voxel-oriented patch (VOP) features, in the manner of SemanticPaint: for a surface point, a
// square patch of CIELab colours sampled in the tangent plane, in a frame oriented by the surface
// normal and the patch's dominant colour-gradient direction (so a texture looks the same whichever
// way the camera saw it), followed by the normal, the height above the ground and the height of
// the top of the surface stacked above the point (VopOptions::column_*). The colours come
// through SurfaceColourSource, so the same code runs on the map, on a synthetic scene in tests, or
// on any other coloured surface. Deterministic: the same surface gives the same bits.
#pragma once

#include <cstddef>
#include <span>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "common/status.h"
#include "server/semantics/label_store.h"

namespace paintbrush::semantics {

// Colour of a surface near a 3D point. Implementations used with ComputeVops must allow
// concurrent calls from several threads (const and free of shared mutable state).
class SurfaceColourSource {
 public:
  virtual ~SurfaceColourSource() = default;
  // sRGB colour in [0, 1]³ of the surface nearest p_W, or false where there is no surface nearby.
  virtual bool ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const = 0;
  // ColourAt for each of `points_W` (rgb[i], found[i]): what ComputeVop calls, once per patch, so
  // that a source can keep lookup state (e.g. a grid accessor's cached path) across the points of
  // one call. Must give what ColourAt gives point by point; the default does exactly that.
  virtual void ColoursAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* rgb,
                         bool* found) const;
  // RgbToLab of what ColoursAt gives (lab[i] untouched where found[i] is false): what VOP
  // patches sample. The default converts ColoursAt's colours; a source of few distinct colours
  // (8 bits a channel) may memoise the conversion, as long as the bits are RgbToLab's.
  virtual void LabsAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* lab,
                      bool* found) const;
};

// Surface colours stored per voxel (e.g. copied out of the map's colour grid); a point takes the
// colour of its voxel, or of the nearest coloured voxel in the 3×3×3 around it. An open-addressing
// table (linear probing), since a VOP looks up hundreds of voxels. Set() is NOT thread safe;
// concurrent ColourAt/ColoursAt are, once filled.
class VoxelColourSource : public SurfaceColourSource {
 public:
  explicit VoxelColourSource(float voxel_size_m) : voxel_size_m_(voxel_size_m) {}
  void Set(const VoxelKey& key, const Eigen::Vector3f& rgb);
  bool ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const override;
  size_t size() const { return size_; }

 private:
  struct Slot {
    VoxelKey key;
    Eigen::Vector3f rgb = Eigen::Vector3f::Zero();  // initialised: Grow() copies empty slots too
    bool used = false;
  };
  const Slot* Find(const VoxelKey& key) const;
  void Grow();

  const float voxel_size_m_;
  std::vector<Slot> slots_;  // capacity a power of two, at most half full
  size_t size_ = 0;
};

struct VopOptions {
  // Samples per side of the patch (odd, so that the voxel is the centre sample).
  int patch_size = 13;
  // Distance between neighbouring samples in the tangent plane, metres (one 4 cm voxel).
  float sample_spacing_m = 0.04f;
  // "Up" in the world frame; height is measured along it.
  Eigen::Vector3f up_W = Eigen::Vector3f::UnitZ();
  // Height of the ground along up_W, metres.
  float ground_height_m = 0;
  // Bins of the histogram of gradient directions that picks the dominant direction.
  int orientation_bins = 36;
  // The column top: walking up from the point along up_W in steps of column_step_m, the highest
  // height (above the ground) at which there is still observed surface nearby, across gaps of at
  // most column_max_gap_m, and at most column_max_height_m. What a patch cannot see: whether a
  // surface is the foot of something tall (a facade, a trunk) or of something knee- or waist-high
  // (a bin, a kerb), whatever its colour.
  float column_step_m = 0.08f;
  float column_max_gap_m = 0.2f;
  float column_max_height_m = 3.0f;
};
// INVALID_ARGUMENT naming the first field out of range.
Status Validate(const VopOptions& options);

// Where a descriptor's geometric numbers are: after patch_size² × 3 colours (L, a, b per sample,
// row by row), the normal (3 floats, from `normal`), the height and the column top.
struct VopLayout {
  int normal, height, top;
};
VopLayout VopLayoutOf(const VopOptions& options);

// Floats per descriptor: the colours, the normal, the height and the column top. 512 for the
// defaults.
int VopFeatureSize(const VopOptions& options);

struct SurfacePoint {
  Eigen::Vector3f position_W;
  Eigen::Vector3f normal_W;  // unit length (normalised again here)
};

// One descriptor into `out` (VopFeatureSize floats). Samples with no surface take the centre's
// colour (or Lab 0 if the centre has none either).
void ComputeVop(const SurfaceColourSource& source, const SurfacePoint& point,
                const VopOptions& options, float* out);

// The column top of a point at `height` above the ground (VopOptions::column_*): its own height
// if it is at or above column_max_height_m.
float ColumnTop(const SurfaceColourSource& source, const Eigen::Vector3f& p_W, float height,
                const VopOptions& options);

// Descriptors of many points, row-major into `out` (points.size() × VopFeatureSize), parallel
// over points on all cores.
void ComputeVops(const SurfaceColourSource& source, std::span<const SurfacePoint> points,
                 const VopOptions& options, float* out);

// sRGB in [0, 1] to CIELab (D65): L in [0, 100], a and b roughly in [-128, 128].
Eigen::Vector3f RgbToLab(const Eigen::Vector3f& rgb);

}  // namespace paintbrush::semantics
