// The simulator's World on its own: exact hits of every primitive shape against closed-form
// values, validation in Create, and rendered views that agree with Cast on every pixel (also where
// large quads reach behind the camera, which the per-view culling must not lose).
#include "client/sim/world.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "client/sim/room_trajectory.h"
#include "client/sim/world_building.h"

namespace paintbrush::client::sim {
namespace {

constexpr double kSqrt2 = std::numbers::sqrt2;

std::vector<ClassInfo> OneClass() { return {{0, "thing", {255, 255, 255}}}; }

Result<World> WorldOf(std::vector<Primitive> primitives) {
  return World::Create(OneClass(), 0, {Material{}}, std::move(primitives), {}, Lighting{});
}

Primitive Make(Shape shape, const Eigen::Vector3d& centre, const Eigen::Vector3d& half,
               const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  return MakePrimitive(shape, centre, half, R, 0, 0, 0);
}

TEST(World, SphereHitIsTheNearerRoot) {
  const Result<World> world =
      WorldOf({Make(Shape::kSphere, {3, 0, 1}, Eigen::Vector3d::Constant(0.5))});
  ASSERT_TRUE(world.ok()) << world.status().ToString();
  // Along the x axis through the centre, and off it by 0.3 (the chord's near end).
  RayHit hit = world->Cast({0, 0, 1}, {1, 0, 0});
  ASSERT_EQ(hit.primitive, 0);
  EXPECT_DOUBLE_EQ(hit.t, 2.5);
  EXPECT_NEAR((hit.normal_P - Eigen::Vector3d(-1, 0, 0)).norm(), 0.0, 1e-12);
  hit = world->Cast({0, 0.3, 1}, {2, 0, 0});  // t in units of |d| = 2
  ASSERT_EQ(hit.primitive, 0);
  EXPECT_NEAR(hit.t, (3 - std::sqrt(0.25 - 0.09)) / 2, 1e-12);
  EXPECT_FALSE(world->Cast({0, 0.51, 1}, {1, 0, 0}).hit());
  EXPECT_FALSE(world->Cast({0, 0, 1}, {-1, 0, 0}).hit());  // behind the origin
}

TEST(World, TurnedBoxHitsItsEdgeAndReportsTheFace) {
  const Eigen::Matrix3d R = RotationZ(std::numbers::pi / 4);
  const Result<World> world = WorldOf({Make(Shape::kBox, {2, 0, 0.5}, {0.3, 0.3, 0.5}, R),
                                       Make(Shape::kBox, {5, 0, 0.5}, {0.5, 0.5, 0.5})});
  ASSERT_TRUE(world.ok()) << world.status().ToString();
  const RayHit edge = world->Cast({0, 0, 0.5}, {1, 0, 0});
  ASSERT_EQ(edge.primitive, 0);
  EXPECT_NEAR(edge.t, 2 - 0.3 * kSqrt2, 1e-12);
  // 5 cm off the edge towards +y: the box's +y face, which runs at 45° away from the edge.
  const RayHit face = world->Cast({0, 0.05, 0.5}, {1, 0, 0});
  ASSERT_EQ(face.primitive, 0);
  EXPECT_NEAR(face.t, 2 - 0.3 * kSqrt2 + 0.05, 1e-12);
  EXPECT_EQ(face.face, 3);  // axis y, the ray heading to −y in the box's frame
  EXPECT_EQ(face.normal_P, Eigen::Vector3d(0, 1, 0));
  // The aligned box behind it, from above: its top face at z = 1.
  const RayHit top = world->Cast({5, 0.2, 3}, {0, 0, -1});
  ASSERT_EQ(top.primitive, 1);
  EXPECT_DOUBLE_EQ(top.t, 2.0);
  EXPECT_EQ(top.face, 5);  // axis z, entered against +z
  EXPECT_EQ(top.normal_P, Eigen::Vector3d(0, 0, 1));
}

TEST(World, CylinderHitsItsSideAndItsCaps) {
  const Result<World> world = WorldOf({Make(Shape::kCylinder, {0, 0, 1}, {0.4, 0.4, 1.0})});
  ASSERT_TRUE(world.ok()) << world.status().ToString();
  const RayHit side = world->Cast({-2, 0.2, 1.5}, {1, 0, 0});
  ASSERT_TRUE(side.hit());
  EXPECT_EQ(side.face, 0);
  EXPECT_NEAR(side.t, 2 - std::sqrt(0.16 - 0.04), 1e-12);
  EXPECT_NEAR(side.normal_P.z(), 0.0, 1e-15);
  const RayHit top = world->Cast({0.1, 0.1, 5}, {0, 0, -1});
  ASSERT_TRUE(top.hit());
  EXPECT_EQ(top.face, 1);
  EXPECT_DOUBLE_EQ(top.t, 3.0);
  const RayHit bottom = world->Cast({0.1, 0.1, -1}, {0, 0, 1});
  ASSERT_TRUE(bottom.hit());
  EXPECT_EQ(bottom.face, 2);
  EXPECT_DOUBLE_EQ(bottom.t, 1.0);
  EXPECT_FALSE(world->Cast({-2, 0.41, 1.5}, {1, 0, 0}).hit());
}

TEST(World, QuadsAreBoundedAndPlanesAreNot) {
  // A vertical quad at x = 2 (P's z along W's x) and the ground plane.
  Eigen::Matrix3d R;
  R << 0, 0, 1, 1, 0, 0, 0, 1, 0;  // columns: P's x = W's y, P's y = W's z, P's z = W's x
  const Result<World> world = WorldOf(
      {Make(Shape::kQuad, {2, 0, 1}, {0.5, 1.0, 0}, R), Make(Shape::kPlane, {0, 0, 0}, {0, 0, 0})});
  ASSERT_TRUE(world.ok()) << world.status().ToString();
  const RayHit quad = world->Cast({0, 0.4, 1.9}, {1, 0, 0});
  ASSERT_EQ(quad.primitive, 0);
  EXPECT_DOUBLE_EQ(quad.t, 2.0);
  EXPECT_EQ(quad.face, 1);  // seen from its −z side
  EXPECT_NEAR((quad.p_P - Eigen::Vector3d(0.4, 0.9, 0)).norm(), 0.0, 1e-12);
  EXPECT_FALSE(world->Cast({0, 0.6, 1.0}, {1, 0, 0}).hit());  // beside the quad
  const RayHit ground = world->Cast({100, -50, 2}, {1, 1, -1});
  ASSERT_EQ(ground.primitive, 1);
  EXPECT_DOUBLE_EQ(ground.t, 2.0);
  EXPECT_EQ(ground.normal_P, Eigen::Vector3d(0, 0, 1));
}

TEST(World, CreateRejectsBadPrimitives) {
  Primitive bad_material = Make(Shape::kBox, {0, 0, 0}, {1, 1, 1});
  bad_material.material = 1;
  EXPECT_EQ(WorldOf({bad_material}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WorldOf({Make(Shape::kBox, {0, 0, 0}, {1, 1, 1}, 2 * Eigen::Matrix3d::Identity())})
                .status()
                .code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(WorldOf({Make(Shape::kSphere, {0, 0, 0}, {0, 1, 1})}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_TRUE(WorldOf({Make(Shape::kPlane, {0, 0, 0}, {0, 0, 0})}).ok());
}

// A closed room of quads (floor, ceiling, four walls, each a little larger than the room) with
// a box, a sphere and a cylinder, seen along the analytic room's walk: the walls reach behind the
// camera, so their projections have points far off the image next to nearly coincident corners.
TEST(World, RenderAgreesWithCastOnEveryPixelInsideARoomOfQuads) {
  std::vector<Primitive> primitives;
  const Eigen::Vector3d half_room(4.0, 3.0, 1.5), centre(0, 0, 1.5);
  for (int k = 0; k < 3; ++k) {
    const int s = (k + 1) % 3, t = (k + 2) % 3;
    Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
    R(s, 0) = R(t, 1) = R(k, 2) = 1.0;
    for (const double side : {-1.0, 1.0}) {
      Eigen::Vector3d c = centre;
      c[k] += side * half_room[k];
      primitives.push_back(Make(Shape::kQuad, c, {half_room[s] + 0.01, half_room[t] + 0.01, 0}, R));
    }
  }
  primitives.push_back(Make(Shape::kBox, {0.5, 0.2, 0.4}, {0.3, 0.4, 0.4}, RotationZ(0.4)));
  primitives.push_back(Make(Shape::kSphere, {-0.8, -0.3, 0.35}, Eigen::Vector3d::Constant(0.35)));
  primitives.push_back(Make(Shape::kCylinder, {1.5, -0.6, 0.5}, {0.2, 0.2, 0.5}));
  const Result<World> world = WorldOf(std::move(primitives));
  ASSERT_TRUE(world.ok()) << world.status().ToString();

  const PinholeCamera camera = PinholeCamera::Centred(320, 240, 262.5);
  int views = 0, disagreements = 0, misses = 0;
  for (uint32_t seed : {1u, 2u, 3u}) {
    const RoomTrajectory walk(seed);
    for (int64_t i = 5; i < 150; i += 12) {
      const Eigen::Isometry3d T_W_C = walk.HeldOutPose(i);
      const ViewRender view = world->Render(camera, T_W_C, {.colour = false, .ir = false});
      for (int v = 0; v < camera.height; ++v) {
        for (int u = 0; u < camera.width; ++u) {
          const Eigen::Vector3d d_W = T_W_C.linear() * camera.Unproject(u, v, 1.0);
          const RayHit hit = world->Cast(T_W_C.translation(), d_W);
          misses += !hit.hit();
          disagreements += view.surface_id.at<uint16_t>(v, u) != hit.primitive + 1 ||
                           view.depth_m.at<float>(v, u) != static_cast<float>(hit.t);
        }
      }
      ++views;
    }
  }
  EXPECT_EQ(views, 39);
  EXPECT_EQ(misses, 0) << "the room is closed";
  EXPECT_EQ(disagreements, 0);
}

}  // namespace
}  // namespace paintbrush::client::sim
