// The built-in analytic room: a closed box-shaped room with boxes and spheres in it, as a small
// simulator World (client/sim/world.h) whose exact ray casting renders depth (metres along the
// optical axis), colour (the world's procedural materials under one lamp) and surface ids. Ground
// truth for the whole pipeline: every depth value and every distance is exact up to floating
// point, and the same seed gives byte-identical images. What is the room's own lives here: its
// layout from the seed, its surface ids and its exact distances.
//
// Conventions: world frame W has z up; the room is the inside of x ∈ [−4, 4] m, y ∈ [−3, 3] m,
// z ∈ [0, 3] m (floor at z = 0, ceiling at z = 3). Camera frame C is x right, y down, z forward;
// poses are T_W_C. Pixel (u, v) is the centre of column u, row v (PinholeCamera::Unproject).
// Colours do not depend on the viewpoint (Lambertian surfaces, one fixed light, no shadows), so a
// surface point has the same colour in every frame.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "client/sim/room_trajectory.h"
#include "client/sim/world.h"
#include "common/geometry.h"

namespace paintbrush::client {

// A solid box with its own axes B (possibly rotated). Value type.
struct RoomBox {
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_extents = Eigen::Vector3d::Constant(0.25);  // along the axes of B
  Eigen::Matrix3d R_W_B = Eigen::Matrix3d::Identity();
  sim::Material material;
};

// A solid sphere; R_W_S orients its texture only. Value type.
struct RoomSphere {
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();
  double radius = 0.25;
  Eigen::Matrix3d R_W_S = Eigen::Matrix3d::Identity();
  sim::Material material;  // on a sphere kStripes are segments, like a beach ball
};

// The objects in the room. The room itself (walls, floor, ceiling) is always there. Value type.
struct RoomLayout {
  std::vector<RoomBox> boxes;
  std::vector<RoomSphere> spheres;
};

// Ids in RoomRender::surface_id: the six room faces, then boxes, then spheres. They are the room
// world's primitive indices + 1 (sim::ViewRender::surface_id).
enum RoomSurfaceId : uint8_t {
  kNoSurface = 0,  // a ray that meets no face: never from inside the room
  kFloor = 1,
  kCeiling = 2,
  kWallMinusX = 3,
  kWallPlusX = 4,
  kWallMinusY = 5,
  kWallPlusY = 6,
  kFirstObjectSurface = 7,
};

// One rendered view.
struct RoomRender {
  cv::Mat depth_m;     // CV_32FC1, metres along the optical axis (not ray length)
  cv::Mat colour_bgr;  // CV_8UC3, or empty when only depth was asked for
  cv::Mat surface_id;  // CV_8UC1, RoomSurfaceId or the object's id (BoxSurfaceId, SphereSurfaceId)
};

// The room and its objects. Immutable after construction: every method is const and thread safe.
// Rendering is sim::World::Render's (the OpenCV thread pool, both cores here).
class RoomScene {
 public:
  static constexpr double kHalfX = 4.0;   // room spans x ∈ [−kHalfX, kHalfX]
  static constexpr double kHalfY = 3.0;   // y ∈ [−kHalfY, kHalfY]
  static constexpr double kHeight = 3.0;  // z ∈ [0, kHeight]
  // Horizontal distance RandomLayout keeps between every object and the trajectory's path (so the
  // walker's body has room, and the camera stays ≥ 0.5 m from every surface even at held-out
  // poses).
  static constexpr double kPathClearanceM = 0.75;
  // Tops of the objects RandomLayout places stay at or below this height (m).
  static constexpr double kMaxObjectTopM = 1.5;

  // The layout RandomLayout(seed, RoomTrajectory(seed)): clear of the trajectory of the same seed.
  explicit RoomScene(uint32_t seed);
  // A given layout (empty for a bare room). Objects must lie inside the room; at most 249 objects
  // (surface ids are 8-bit).
  explicit RoomScene(RoomLayout layout);

  // 4–6 boxes standing on the floor (the first two axis-aligned, the others turned about z), 3–4
  // spheres (one resting on a box top when a box is big enough, the others on the floor), none
  // overlapping, all inside the room and kPathClearanceM from `trajectory`'s path. The first box
  // and the first floor sphere stand in the middle, inside the path's loop, where the camera looks.
  // Distinct colours and patterns per object. Deterministic in `seed`.
  static RoomLayout RandomLayout(uint32_t seed, const RoomTrajectory& trajectory);

  // Depth, colour and surface ids of the view of `camera` at pose T_W_C. The camera must be inside
  // the room; then every pixel sees a surface.
  RoomRender Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const;
  // Depth only (no shading; faster).
  cv::Mat RenderDepth(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const;
  // Colour only (renders depth too, discarded).
  cv::Mat RenderColour(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const;

  // Exact Euclidean distance from p_W to the nearest surface (walls, floor, ceiling, any face of
  // any object, including faces hidden against the floor).
  double DistanceToSurface(const Eigen::Vector3d& p_W) const;
  // DistanceToSurface, negative inside an object or outside the room (positive in free space).
  double SignedDistance(const Eigen::Vector3d& p_W) const;

  const RoomLayout& layout() const { return layout_; }
  // The room as a simulator world: the six faces (planes), then the boxes, then the spheres;
  // classes floor, ceiling, wall, box, sphere. Its Cast serves rays from inside the room.
  const sim::World& world() const { return world_; }
  int BoxSurfaceId(int box_index) const { return kFirstObjectSurface + box_index; }
  int SphereSurfaceId(int sphere_index) const {
    return kFirstObjectSurface + static_cast<int>(layout_.boxes.size()) + sphere_index;
  }
  // "floor", "wall +x", "box 2", "sphere 0", ... for a surface id.
  std::string SurfaceName(int surface_id) const;

 private:
  void Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C, bool with_colour,
              RoomRender* out) const;

  const RoomLayout layout_;
  const sim::World world_;
};

}  // namespace paintbrush::client
