// The street simulation against its own ground truth: determinism, depth and poses that agree
// between frames, the laser dot where its 3D point projects, and the world's classes and hard
// cases where a person would expect them.
#include <gtest/gtest.h>

#include <algorithm>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <set>
#include <vector>

#include "client/sim/street_simulator.h"
#include "tests/mat_bytes.h"

namespace paintbrush::client::sim {
namespace {

using paintbrush::testing::SameBytes;

bool SameFrame(const SimFrame& a, const SimFrame& b) {
  return a.stamp_ns == b.stamp_ns && a.T_W_C.matrix() == b.T_W_C.matrix() &&
         SameBytes(a.left_bgr, b.left_bgr) && SameBytes(a.right_bgr, b.right_bgr) &&
         SameBytes(a.ir_left, b.ir_left) && SameBytes(a.ir_right, b.ir_right) &&
         SameBytes(a.depth_m, b.depth_m) && SameBytes(a.right_depth_m, b.right_depth_m) &&
         SameBytes(a.class_id, b.class_id) && SameBytes(a.hard_mask, b.hard_mask) &&
         SameBytes(a.surface_id, b.surface_id) && a.laser.on == b.laser.on &&
         a.laser.hit == b.laser.hit && a.laser.point_W == b.laser.point_W;
}

std::unique_ptr<StreetSimulator> MakeSimulator(uint32_t seed) {
  StreetSimOptions options;
  options.seed = seed;
  Result<std::unique_ptr<StreetSimulator>> sim = StreetSimulator::Create(options);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  return std::move(sim).value();
}

TEST(StreetSimTest, SameSeedGivesByteIdenticalFramesOnAnyThreadCount) {
  const auto a = MakeSimulator(7), b = MakeSimulator(7);
  const int threads = cv::getNumThreads();
  for (uint64_t i : {0u, 41u, 233u}) {
    const SimFrame fa = a->Frame(i);
    cv::setNumThreads(1);
    const SimFrame fb = b->Frame(i);
    cv::setNumThreads(threads);
    EXPECT_TRUE(SameFrame(fa, fb)) << "frame " << i;
  }
}

TEST(StreetSimTest, DifferentSeedsGiveDifferentStreets) {
  const auto a = MakeSimulator(1), b = MakeSimulator(2);
  const SimFrame fa = a->Frame(30), fb = b->Frame(30);
  EXPECT_FALSE(SameBytes(fa.left_bgr, fb.left_bgr));
  EXPECT_FALSE(SameBytes(fa.ir_left, fb.ir_left));
  const auto& pa = a->world().primitives();
  const auto& pb = b->world().primitives();
  bool same_layout = pa.size() == pb.size();
  for (size_t k = 0; same_layout && k < pa.size(); ++k)
    same_layout = pa[k].centre_W == pb[k].centre_W;
  EXPECT_FALSE(same_layout);
  // Frames of one simulation differ from each other too (it walks).
  EXPECT_FALSE(SameBytes(a->Frame(30).left_bgr, a->Frame(31).left_bgr));
}

TEST(StreetSimTest, RejectsInvalidOptions) {
  StreetSimOptions options;
  options.rig.width = 4;
  EXPECT_EQ(StreetSimulator::Create(options).status().code(), StatusCode::kInvalidArgument);
  options = {};
  options.rig.baseline_m = -0.2;
  EXPECT_EQ(StreetSimulator::Create(options).status().code(), StatusCode::kInvalidArgument);
  options = {};
  options.rate_hz = 0;
  EXPECT_EQ(StreetSimulator::Create(options).status().code(), StatusCode::kInvalidArgument);
}

// Inverse depth of a plane is affine in the pixel coordinates, so bilinear interpolation of 1/z
// between four pixels on the same flat face is exact.
double InterpolatedDepth(const cv::Mat& depth, double u, double v) {
  const int u0 = static_cast<int>(std::floor(u)), v0 = static_cast<int>(std::floor(v));
  const double fu = u - u0, fv = v - v0;
  const auto inv = [&](int du, int dv) { return 1.0 / depth.at<float>(v0 + dv, u0 + du); };
  const double top = inv(0, 0) * (1 - fu) + inv(1, 0) * fu;
  const double bottom = inv(0, 1) * (1 - fu) + inv(1, 1) * fu;
  return 1.0 / (top * (1 - fv) + bottom * fv);
}

// Back-projects GT depth of frame `a` with its pose, projects into frame `b` and compares with
// b's GT depth there. Pixels whose four neighbours in `b` are on the same flat face as the point
// are compared (the face is identified by casting the pixel rays, the depths come from the
// images). Returns the absolute 3D differences (m).
std::vector<double> CrossFrameErrors(const World& world, const SimFrame& a, const cv::Mat& depth_b,
                                     const Eigen::Isometry3d& T_W_B) {
  const PinholeCamera& camera = a.camera;
  const Eigen::Isometry3d T_B_W = T_W_B.inverse();
  const auto face_of = [&](const Eigen::Isometry3d& T_W_C, double u, double v) {
    const Eigen::Vector3d d_W = T_W_C.linear() * camera.Unproject(u, v, 1.0);
    const RayHit hit = world.Cast(T_W_C.translation(), d_W);
    return hit.hit() ? hit.primitive * 8 + hit.face : -1;
  };
  std::vector<double> errors;
  for (int v = 3; v < camera.height - 3; v += 7) {
    for (int u = 3; u < camera.width - 3; u += 7) {
      const float z = a.depth_m.at<float>(v, u);
      if (!(z > 0) || z > 25) continue;
      const Eigen::Vector3d p_W = a.T_W_C * camera.Unproject(u, v, z);
      const Eigen::Vector3d p_B = T_B_W * p_W;
      if (p_B.z() < 0.3) continue;
      const Eigen::Vector2d px = camera.Project(p_B);
      if (px.x() < 0 || px.y() < 0 || px.x() >= camera.width - 1 || px.y() >= camera.height - 1) {
        continue;
      }
      const int face = face_of(a.T_W_C, u, v);
      const int prim = face / 8;
      const Shape shape = world.primitives()[prim].shape;
      if (shape == Shape::kCylinder || shape == Shape::kSphere) continue;  // curved
      const int u0 = static_cast<int>(std::floor(px.x())),
                v0 = static_cast<int>(std::floor(px.y()));
      bool same = true;
      for (int dv = 0; dv <= 1 && same; ++dv) {
        for (int du = 0; du <= 1 && same; ++du) {
          same =
              face_of(T_W_B, u0 + du, v0 + dv) == face && depth_b.at<float>(v0 + dv, u0 + du) > 0;
        }
      }
      if (!same) continue;  // occluded in b, or at an edge
      const double z_b = InterpolatedDepth(depth_b, px.x(), px.y());
      const Eigen::Vector3d q_W = T_W_B * camera.Unproject(px.x(), px.y(), z_b);
      errors.push_back((q_W - p_W).norm());
    }
  }
  return errors;
}

TEST(StreetSimTest, GroundTruthDepthAndPosesAgreeBetweenFramesAndCameras) {
  const auto sim = MakeSimulator(3);
  for (const auto& [i, j] : {std::pair<uint64_t, uint64_t>{20, 26}, {140, 150}, {400, 403}}) {
    const SimFrame a = sim->Frame(i), b = sim->Frame(j);
    const std::vector<double> between = CrossFrameErrors(sim->world(), a, b.depth_m, b.T_W_C);
    const std::vector<double> stereo =
        CrossFrameErrors(sim->world(), a, a.right_depth_m, a.T_W_R());
    for (const auto* errors : {&between, &stereo}) {
      ASSERT_GT(errors->size(), 1000u) << "frames " << i << ", " << j;
      const double worst = *std::max_element(errors->begin(), errors->end());
      EXPECT_LE(worst, 1e-3) << "frames " << i << ", " << j << ": " << errors->size() << " points";
    }
  }
}

// Sub-pixel centre of the laser dot in an IR image: the intensity-weighted centroid of what the
// dot adds over the same image rendered with the pointer off (same sensor noise).
Eigen::Vector2d DotCentroid(const cv::Mat& with_dot, const cv::Mat& without,
                            const Eigen::Vector2d& near) {
  double sum = 0, su = 0, sv = 0;
  const int r = 12;
  for (int v = std::max(0, int(near.y()) - r); v <= std::min(with_dot.rows - 1, int(near.y()) + r);
       ++v) {
    for (int u = std::max(0, int(near.x()) - r);
         u <= std::min(with_dot.cols - 1, int(near.x()) + r); ++u) {
      const double w = double(with_dot.at<uchar>(v, u)) - double(without.at<uchar>(v, u));
      if (w <= 0) continue;
      sum += w;
      su += w * u;
      sv += w * v;
    }
  }
  return sum > 0 ? Eigen::Vector2d(su / sum, sv / sum) : Eigen::Vector2d(-1, -1);
}

TEST(StreetSimTest, LaserPointReprojectsOntoItsDotInBothCameras) {
  const auto sim = MakeSimulator(1);
  const PinholeCamera camera = sim->rig().camera();
  int checked = 0;
  std::set<uint8_t> classes_painted;
  for (uint64_t i = 0; i < 1200; i += 7) {
    const LaserTruth laser = sim->Laser(i);
    if (!laser.hit) continue;
    classes_painted.insert(laser.class_id);
    if (!laser.visible[0] || !laser.visible[1] || checked >= 6) continue;
    const SimFrame frame = sim->Frame(i);
    LaserTruth off = laser;
    off.hit = false;
    const SimFrame dark = sim->rig().Render(i, frame.stamp_ns, sim->RigPose(i), off);
    const Eigen::Isometry3d poses[2] = {frame.T_W_C, frame.T_W_R()};
    const cv::Mat* ir[2] = {&frame.ir_left, &frame.ir_right};
    const cv::Mat* ir_dark[2] = {&dark.ir_left, &dark.ir_right};
    for (int cam = 0; cam < 2; ++cam) {
      const Eigen::Vector2d projected = camera.Project(poses[cam].inverse() * laser.point_W);
      EXPECT_LE((projected - laser.pixel[cam]).norm(), 1e-9);
      // The dot's 3D point lies on the beam from the pointer and on the visible surface.
      const Eigen::Vector2d found = DotCentroid(*ir[cam], *ir_dark[cam], laser.pixel[cam]);
      EXPECT_LE((found - projected).norm(), 0.5) << "frame " << i << " camera " << cam;
    }
    // The GT depth at the dot's pixel is the dot's depth (the surface the beam hit).
    const Eigen::Vector2d& px = laser.pixel[0];
    const double z = (frame.T_W_C.inverse() * laser.point_W).z();
    EXPECT_NEAR(frame.depth_m.at<float>(cvRound(px.y()), cvRound(px.x())), z, 0.05 * z);
    ++checked;
  }
  EXPECT_GE(checked, 4);
  EXPECT_GE(classes_painted.size(), 2u);  // strokes paint more than one kind of object
}

TEST(StreetSimTest, FramesShowTheStreetsClassesAndHardCases) {
  const auto sim = MakeSimulator(1);
  std::set<uint8_t> seen;
  int textureless = 0, overexposed = 0;
  // One frame every ~10 s over a whole loop of the walk.
  const double loop_s = sim->walk().LoopLengthM() / StreetWalk::kMeanSpeedMps;
  for (double t = 0; t < loop_s; t += 10) {
    const uint64_t i = static_cast<uint64_t>(t * sim->options().rate_hz);
    const RgbdFrame frame = sim->LeftRgbd(i);
    ViewRender view =
        sim->world().Render(frame.camera, frame.T_W_C, {.colour = false, .ir = false});
    for (int v = 0; v < view.class_id.rows; v += 4) {
      for (int u = 0; u < view.class_id.cols; u += 4) {
        seen.insert(view.class_id.at<uchar>(v, u));
        textureless += (view.hard_mask.at<uchar>(v, u) & kMaskTextureless) != 0;
        overexposed += (view.hard_mask.at<uchar>(v, u) & kMaskOverexposed) != 0;
        // Sky pixels have no depth, everything else positive depth.
        EXPECT_EQ(view.depth_m.at<float>(v, u) > 0, view.surface_id.at<uint16_t>(v, u) != 0);
      }
    }
  }
  for (uint8_t c :
       {kBackground, kBuilding, kRoad, kPavement, kTree, kBin, kCrossing, kBusStop, kCar}) {
    EXPECT_TRUE(seen.count(c)) << "class " << sim->world().ClassName(c) << " never seen";
  }
  EXPECT_GT(textureless, 100);
  EXPECT_GT(overexposed, 100);
}

TEST(StreetSimTest, WalkMovesAtHumanSpeedWithTheHeadAtEyeHeight) {
  const auto sim = MakeSimulator(5);
  const double rate = sim->options().rate_hz;
  double walked = 0;
  for (uint64_t i = 0; i < 300; ++i) {
    const Eigen::Vector3d a = sim->walk().FeetAt(i / rate), b = sim->walk().FeetAt((i + 1) / rate);
    walked += (b - a).head<2>().norm();
    const Eigen::Isometry3d T = sim->RigPose(i);
    EXPECT_NEAR(T.translation().z() - a.z(), StreetWalk::kEyeHeightM, 0.1);
    EXPECT_LT((T.linear() * T.linear().transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  }
  const double speed = walked / (300 / rate);
  EXPECT_GT(speed, 1.1);
  EXPECT_LT(speed, 1.6);
}

}  // namespace
}  // namespace paintbrush::client::sim
