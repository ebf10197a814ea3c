// The simulator's world: solid primitives (boxes, possibly rotated; cylinders; spheres; quads;
// infinite planes), each with a semantic class, an object id and a procedural material, under one
// sun and a procedural sky. Exact ray casting gives, per pixel, depth, colour, an IR radiance,
// class id, surface id and a mask of the patches where stereo is expected to fail (textureless or
// over-exposed materials). Worlds (street, office, the analytic room) are built by their own
// files.
//
// Conventions: world frame W has z up (ground at z ≈ 0). Camera frame C is x right, y down,
// z forward; poses are T_W_C. Pixel (u, v) is the centre of column u, row v
// (PinholeCamera::Unproject). Colours are view-independent (Lambertian, no shadows), so a surface
// point has the same colour in both cameras and in every frame; only the IR image has a
// view-dependent term (specular glints).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "common/geometry.h"
#include "common/status.h"

namespace paintbrush::client::sim {

// One semantic class: id as stored in class images, name, display colour of label images.
struct ClassInfo {
  uint8_t id = 0;
  std::string name;
  cv::Vec3b colour_bgr{0, 0, 0};
};

// Bits of the per-pixel hard-case mask (ViewRender::hard_mask).
enum HardMaskBit : uint8_t {
  kMaskTextureless = 1,  // uniform material: stereo has nothing to match
  kMaskOverexposed = 2,  // sunlit beyond the sensor's range: saturated, no texture left
};

// How a surface is painted. Every pattern except kPlain also gets `grain` (fine multi-scale noise)
// unless grain is false, so that stereo and feature tracking work on it.
enum class Pattern : uint8_t {
  kPlain,        // uniform base colour (with grain = false: textureless)
  kNoise,        // blotches of base and accent at scale_m
  kRoad,         // asphalt speckle with lane markings (face coordinates of the road's top face)
  kZebra,        // white stripes across the face's t axis every scale_m on asphalt
  kPavingSlabs,  // slabs of scale_m with dark joints, colour varying per slab
  kBrick,        // bricks 0.25 × 0.075 m with mortar joints, colour varying per brick
  kBark,         // vertical streaks
  kLeaves,       // high-frequency 3D blotches (on spheres)
  kGlass,        // dark reflective glass with a vertical sky gradient
  kGrass,        // green-brown speckle
  kChecker,      // squares of scale_m in face coordinates, alternately base and accent
  kStripes,      // stripes scale_m wide across the face's s axis, alternately base and accent
};

struct Material {
  Pattern pattern = Pattern::kNoise;
  cv::Vec3b base_bgr{128, 128, 128};
  cv::Vec3b accent_bgr{180, 180, 180};
  float scale_m = 0.2f;
  bool grain = true;
  // Windows on vertical faces (facades): bays of window_bay_m, storeys of storey_m; 0: none.
  // The lowest storey has no windows within door_gap_m of a bay's centre (doors are primitives).
  float window_bay_m = 0, storey_m = 0;
  // Brightness factor of the lit colour; ≥ 2 saturates (a sunlit facade for a shade exposure).
  float exposure = 1.0f;
  // Specular glint strength in the IR image (cars, glass), and IR self-emission (lamp heads).
  float gloss = 0, ir_emission = 0;
  uint8_t hard_mask = 0;  // HardMaskBit set on every pixel of this material
};

enum class Shape : uint8_t { kBox, kCylinder, kSphere, kQuad, kPlane };

// A solid primitive in its own frame P (centre_W, R_W_P). Value type.
//   box:      |x|,|y|,|z| ≤ half_extents
//   cylinder: x² + y² ≤ half_extents.x()², |z| ≤ half_extents.z() (axis along P's z)
//   sphere:   radius half_extents.x()
//   quad:     the two-sided rectangle z = 0, |x| ≤ half_extents.x(), |y| ≤ half_extents.y()
//   plane:    the infinite plane z = 0 (two-sided)
struct Primitive {
  Shape shape = Shape::kBox;
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_W_P = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half_extents = Eigen::Vector3d::Constant(0.5);
  uint8_t class_id = 0;
  uint16_t object_id = 0;  // primitives of one object (a car's body and wheels) share it
  uint16_t material = 0;   // index into the world's materials
};

// A whole object for ground truth and for the laser script: what it is and where.
struct WorldObject {
  uint16_t id = 0;
  uint8_t class_id = 0;
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();      // centre of its bounding box
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  // of the box, in the object's yaw frame
  double yaw = 0;                                          // about z
  // Where a helper would point the laser at it and how far strokes may wander from there (m).
  Eigen::Vector3d aim_W = Eigen::Vector3d::Zero();
  double aim_radius_m = 0.3;
};

// Sun and sky. Value type.
struct Lighting {
  Eigen::Vector3d to_sun_W = Eigen::Vector3d(0.99, 0.0, 0.12).normalized();
  double sun_radius_rad = 0.012;  // drawn larger than the real sun so it is a real distractor
  Eigen::Vector3d sun_bgr = Eigen::Vector3d(0.62, 0.68, 0.72);      // diffuse sunlight
  Eigen::Vector3d ambient_bgr = Eigen::Vector3d(0.42, 0.40, 0.38);  // sky light
  cv::Vec3b horizon_bgr{232, 216, 200}, zenith_bgr{205, 150, 95};
};

// Result of one ray cast. t is in units of the ray direction's length.
struct RayHit {
  double t = 0;
  int primitive = -1;                                  // -1: nothing (sky)
  int face = 0;                                        // shape-specific face number
  Eigen::Vector3d p_P = Eigen::Vector3d::Zero();       // hit point in the primitive's frame
  Eigen::Vector3d normal_P = Eigen::Vector3d::Zero();  // outward unit normal in that frame
  bool hit() const { return primitive >= 0; }
};

// Shading of one surface point.
struct SurfaceSample {
  cv::Vec3b colour_bgr;
  float ir = 0;  // IR radiance, 1 = full scale of an 8-bit IR image
  uint8_t hard_mask = 0;
};

// What to render.
struct RenderParts {
  bool colour = true;
  bool ir = true;
};

// One rendered view.
struct ViewRender {
  cv::Mat depth_m;     // CV_32FC1, metres along the optical axis; 0 where the ray sees the sky
  cv::Mat colour_bgr;  // CV_8UC3 (if asked for)
  cv::Mat ir;          // CV_32FC1 IR radiance before sensor noise (if asked for)
  cv::Mat class_id;    // CV_8UC1, ClassInfo::id; the world's background class for the sky
  cv::Mat surface_id;  // CV_16UC1, primitive index + 1; 0 for the sky
  cv::Mat hard_mask;   // CV_8UC1, HardMaskBit
};

// Immutable after construction: every method is const and thread safe. Rendering runs on the
// client's thread pool (ParallelFor, sized by cv::setNumThreads); each pixel is computed on its
// own, so the result does not depend on the number of threads.
class World {
 public:
  // INVALID_ARGUMENT for material indices or class ids out of range, non-positive extents, non-
  // rotation matrices, duplicate class ids, more than 65534 primitives, or no class table.
  // `background_class` labels the sky.
  static Result<World> Create(std::vector<ClassInfo> classes, uint8_t background_class,
                              std::vector<Material> materials, std::vector<Primitive> primitives,
                              std::vector<WorldObject> objects, Lighting lighting);

  // Nearest hit with t in (t_min, t_max) of the ray o_W + t d_W (d_W need not be unit).
  // `hint`: a primitive the ray probably hits (the neighbouring pixel's), tested first so that
  // cells are searched with a tight bound; the result does not depend on it.
  RayHit Cast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min = 1e-9,
              double t_max = std::numeric_limits<double>::infinity(), int hint = -1) const;
  // Colour, IR radiance and mask of a hit seen along d_W (the IR glint depends on it).
  SurfaceSample Shade(const RayHit& hit, const Eigen::Vector3d& d_W) const;
  // Colour and IR of the sky in direction d_W.
  SurfaceSample Sky(const Eigen::Vector3d& d_W) const;

  // Every pixel's ray gives the hit Cast would give; primary rays are culled per image tile
  // instead of walking the grid. The images' buffers are recycled from released render images.
  ViewRender Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                    RenderParts parts = {}) const;

  const std::vector<ClassInfo>& classes() const { return classes_; }
  // Name of a class id ("unknown 17" when absent).
  std::string ClassName(uint8_t id) const;
  // Label image (CV_8UC3) of a class id image, in the class table's colours.
  cv::Mat ColouriseClasses(const cv::Mat& class_id) const;
  uint8_t background_class() const { return background_class_; }
  const std::vector<Primitive>& primitives() const { return primitives_; }
  const std::vector<Material>& materials() const { return materials_; }
  const std::vector<WorldObject>& objects() const { return objects_; }
  const Lighting& lighting() const { return lighting_; }
  // Grid statistics for benchmarks: cells and primitive references.
  int grid_cells() const { return grid_nx_ * grid_ny_; }

 private:
  World() = default;
  void BuildGrid();
  // Per-view culling of primary rays (World::Render): which primitives each image tile may see.
  struct ViewCulling;
  ViewCulling CullForView(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const;
  // Cast of the ray of pixel (u, v) from the camera origin o_W; the same hit as
  // Cast(o_W, d_W, t_min, ∞, hint).
  RayHit CastPrimary(const ViewCulling& culling, int u, int v, const Eigen::Vector3d& o_W,
                     const Eigen::Vector3d& d_W, double t_min, int hint) const;
  // The start of Cast and CastPrimary: 1 / d_W per axis into *inv_d, and the primitive `hint`
  // (the neighbouring ray's hit, likely this one's too) intersected into *best first.
  void BeginCast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min, int hint,
                 Eigen::Vector3d* inv_d, RayHit* best) const;
  // `inv_d_W`: 1 / d_W per axis (infinite for 0).
  bool IntersectPrimitive(int index, const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W,
                          const Eigen::Vector3d& inv_d_W, double t_min, RayHit* best) const;

  std::vector<ClassInfo> classes_;
  std::vector<int16_t> class_index_;  // class id → index in classes_, −1 if absent
  uint8_t background_class_ = 0;
  std::vector<Material> materials_;
  std::vector<Primitive> primitives_;
  std::vector<Eigen::Matrix3d> R_P_W_;  // transposes, cached
  std::vector<uint8_t> axis_aligned_;   // R_W_P is exactly the identity: no rotation needed
  std::vector<WorldObject> objects_;
  Lighting lighting_;

  // Uniform grid over the xy footprint of the bounded primitives; planes and very wide
  // primitives are tested once per ray.
  std::vector<int> unbounded_;
  double grid_cell_m_ = 4.0;
  Eigen::Vector2d grid_min_ = Eigen::Vector2d::Zero();
  int grid_nx_ = 0, grid_ny_ = 0;
  double z_min_ = 0, z_max_ = 0;      // of all bounded primitives
  std::vector<uint32_t> cell_begin_;  // grid_nx_ * grid_ny_ + 1 offsets into cell_items_
  std::vector<uint32_t> cell_items_;  // primitive indices
  std::vector<float> cell_z_max_;     // top of the highest primitive in the cell
  // World-axis-aligned bounds of every primitive (empty for planes): a cheap slab test before
  // the exact intersection, which most primitives of a cell fail.
  std::vector<Eigen::Vector3d> bounds_lo_, bounds_hi_;
};

}  // namespace paintbrush::client::sim
