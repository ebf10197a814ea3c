// Relative pose: a keyframe (sparse points with grey values) registers onto the map's raycast at a
// wrong predicted pose and recovers the true one; verification accepts it and rejects keyframes
// built to be wrong (from elsewhere, the right geometry with the wrong appearance, none);
// corrections reach the views in bounded steps. The room's exact renders stand in for the map's
// raycast, so the truth is exact.
#include "server/relative_pose.h"

#include <cmath>

#include <gtest/gtest.h>

#include "client/sim/room_scene.h"
#include "client/sim/room_sequence.h"

namespace paintbrush::server {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d Perturbed(const Eigen::Isometry3d& T, const Eigen::Vector3d& dt, double deg) {
  Eigen::Isometry3d out = T;
  out.linear() =
      T.linear() * Eigen::AngleAxisd(deg * kPi / 180, Eigen::Vector3d(0.3, 1, 0.2).normalized())
                       .toRotationMatrix();
  out.translation() += dt;
  return out;
}

// Every 6th pixel of a render as keyframe points, grey from its colour.
std::vector<KeyframePoint> Keyframe(const client::RoomRender& render, const PinholeCamera& cam) {
  std::vector<KeyframePoint> points;
  for (int v = 0; v < render.depth_m.rows; v += 6) {
    for (int u = 0; u < render.depth_m.cols; u += 6) {
      const float z = render.depth_m.at<float>(v, u);
      if (!(z > 0)) continue;
      const cv::Vec3b c = render.colour_bgr.at<cv::Vec3b>(v, u);
      points.push_back(
          {cam.Unproject(u, v, z).cast<float>(), 0.114f * c[0] + 0.587f * c[1] + 0.299f * c[2]});
    }
  }
  return points;
}

class RelativePoseTest : public ::testing::Test {
 protected:
  RelativePoseTest() : room_(client::sim::RoomCamera(320, 240, 262.5), 1) {
    T_true_ = room_.trajectory().PoseAt(1.0);
    T_predicted_ = Perturbed(T_true_, {0.08, -0.05, 0.06}, 2.0);
    map_ = room_.scene().Render(room_.camera(), T_predicted_);
  }

  client::sim::RoomSequence room_;
  Eigen::Isometry3d T_true_, T_predicted_;
  client::RoomRender map_;  // the map's raycast at the predicted pose
};

TEST_F(RelativePoseTest, RegistrationRecoversTheTruePoseAndIsAccepted) {
  const std::vector<KeyframePoint> keyframe =
      Keyframe(room_.scene().Render(room_.camera(), T_true_), room_.camera());
  const Registration r =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, keyframe);
  EXPECT_LT(TranslationBetween(r.T_W_C, T_true_), 0.01);
  EXPECT_LT(DegreesBetween(r.T_W_C, T_true_), 0.3);
  EXPECT_GT(r.inliers, 0.8 * r.points);
  EXPECT_LT(r.rms_m, 0.01);
  EXPECT_GT(r.grey_ncc, 0.8);
  const Verdict verdict = VerifyRegistration(r, T_predicted_);
  EXPECT_TRUE(verdict.accepted) << verdict.reason;
  EXPECT_NEAR(verdict.correction_m, TranslationBetween(T_true_, T_predicted_), 0.01);
  RecordProperty("error_mm", static_cast<int>(TranslationBetween(r.T_W_C, T_true_) * 1000));
}

TEST_F(RelativePoseTest, KeyframesBuiltToBeWrongAreRejected) {
  // A keyframe from elsewhere in the room: 1.5 m and 40 degrees from the prediction.
  const client::RoomScene other(7);  // other objects, for the grey values below
  const std::vector<KeyframePoint> elsewhere =
      Keyframe(room_.scene().Render(room_.camera(), Perturbed(T_true_, {1.2, 0.0, -0.9}, 40.0)),
               room_.camera());
  const Registration a =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, elsewhere);
  EXPECT_FALSE(VerifyRegistration(a, T_predicted_).accepted)
      << a.inliers << " of " << a.points << " rms " << a.rms_m << " ncc " << a.grey_ncc;

  // The right geometry with another room's appearance: the grey values do not match the map's.
  std::vector<KeyframePoint> repainted =
      Keyframe(room_.scene().Render(room_.camera(), T_true_), room_.camera());
  const std::vector<KeyframePoint> other_grey =
      Keyframe(other.Render(room_.camera(), room_.trajectory().PoseAt(3.0)), room_.camera());
  for (size_t i = 0; i < repainted.size(); ++i) {
    repainted[i].grey = other_grey[(i * 7919) % other_grey.size()].grey;
  }
  const Registration b =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, repainted);
  const Verdict vb = VerifyRegistration(b, T_predicted_);
  EXPECT_FALSE(vb.accepted);
  EXPECT_NE(vb.reason.find("grey"), std::string::npos) << vb.reason;

  // No keyframe points: nothing to accept.
  const Registration c =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, {});
  EXPECT_EQ(c.inliers, 0);
  EXPECT_FALSE(VerifyRegistration(c, T_predicted_).accepted);
}

TEST_F(RelativePoseTest, ACorrectionLargerThanDriftIsRejected) {
  const std::vector<KeyframePoint> keyframe =
      Keyframe(room_.scene().Render(room_.camera(), T_true_), room_.camera());
  const Registration r =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, keyframe);
  VerifyOptions strict;
  strict.max_correction_m = 0.05;  // the prediction is 11 cm off
  const Verdict verdict = VerifyRegistration(r, T_predicted_, strict);
  EXPECT_FALSE(verdict.accepted);
  EXPECT_NE(verdict.reason.find("drift"), std::string::npos) << verdict.reason;
}

// The same 11 cm correction against a 5 cm bound: rejected right after an accepted estimate,
// accepted once the member has walked far enough for odometry drift to explain it.
TEST_F(RelativePoseTest, TheDriftBoundGrowsWithTheDistanceWalked) {
  const std::vector<KeyframePoint> keyframe =
      Keyframe(room_.scene().Render(room_.camera(), T_true_), room_.camera());
  const Registration r =
      RegisterKeyframe(map_.depth_m, map_.colour_bgr, room_.camera(), T_predicted_, keyframe);
  VerifyOptions strict;
  strict.max_correction_m = 0.05;
  const DriftModel drift{0.1, 1.0};  // 10 cm per metre walked
  EXPECT_NEAR(BoundsAfterWalking(2.0, strict, drift).max_correction_m, 0.25, 1e-12);
  EXPECT_NEAR(BoundsAfterWalking(2.0, strict, drift).max_correction_deg, 7.0, 1e-12);
  EXPECT_FALSE(
      VerifyRegistration(r, T_predicted_, BoundsAfterWalking(0.0, strict, drift)).accepted);
  EXPECT_FALSE(
      VerifyRegistration(r, T_predicted_, BoundsAfterWalking(0.3, strict, drift)).accepted);
  const Verdict walked =
      VerifyRegistration(r, T_predicted_, BoundsAfterWalking(1.0, strict, drift));
  EXPECT_TRUE(walked.accepted) << walked.reason;
}

// A textured wall facing the camera 3 m away: geometry fixes the distance and the tilt but not a
// slide along the wall (as ground and facades leave a walk along a street free); the grey does.
class TexturedWallTest : public ::testing::Test {
 protected:
  static constexpr double kWallZ = 3.0;
  static float Texture(double x, double y) {
    return static_cast<float>(128 + 50 * std::sin(2 * kPi * x / 0.3) * std::cos(2 * kPi * y / 0.4) +
                              30 * std::sin(2 * kPi * (x + y) / 0.7));
  }
  // The wall's depth and colour seen from a camera at `x` (looking along +z), as the raycast's.
  void Render(double x, cv::Mat* depth, cv::Mat* bgr) const {
    *depth = cv::Mat(camera_.height, camera_.width, CV_32FC1, cv::Scalar(kWallZ));
    *bgr = cv::Mat(camera_.height, camera_.width, CV_8UC3);
    for (int v = 0; v < camera_.height; ++v) {
      for (int u = 0; u < camera_.width; ++u) {
        const Eigen::Vector3d p = camera_.Unproject(u, v, kWallZ);
        const uint8_t g = cv::saturate_cast<uint8_t>(Texture(p.x() + x, p.y()));
        bgr->at<cv::Vec3b>(v, u) = cv::Vec3b(g, g, g);
      }
    }
  }
  // Every 4th pixel of the wall seen from the true pose (x = 0); the grey 0.8 times the map's
  // plus 10, as another camera's exposure would give it.
  std::vector<KeyframePoint> Keyframe() const {
    std::vector<KeyframePoint> points;
    for (int v = 2; v < camera_.height; v += 4) {
      for (int u = 2; u < camera_.width; u += 4) {
        const Eigen::Vector3d p = camera_.Unproject(u, v, kWallZ);
        points.push_back({p.cast<float>(), 0.8f * Texture(p.x(), p.y()) + 10});
      }
    }
    return points;
  }
  Eigen::Isometry3d At(double x) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation().x() = x;
    return T;
  }

  const PinholeCamera camera_ = PinholeCamera::Centred(320, 240, 262.5);
};

TEST_F(TexturedWallTest, TheGreyFixesWhatTheGeometryLeavesFree) {
  const Eigen::Isometry3d predicted = At(0.07);  // 7 cm along the wall from the truth
  cv::Mat depth, bgr;
  Render(0.07, &depth, &bgr);
  const std::vector<KeyframePoint> keyframe = Keyframe();

  RegistrationOptions geometry_only;
  geometry_only.grey_blur_px.clear();
  const Registration slid =
      RegisterKeyframe(depth, bgr, camera_, predicted, keyframe, geometry_only);
  EXPECT_GT(TranslationBetween(slid.T_W_C, At(0)), 0.06);  // the wall is flat: no hold along it

  const Registration r = RegisterKeyframe(depth, bgr, camera_, predicted, keyframe);
  EXPECT_LT(TranslationBetween(r.T_W_C, At(0)), 0.005);
  EXPECT_LT(DegreesBetween(r.T_W_C, At(0)), 0.1);
  EXPECT_GT(r.grey_ncc, 0.95);
  EXPECT_TRUE(VerifyRegistration(r, predicted).accepted);
}

TEST(StepTowardsTest, CorrectionsArriveInBoundedSteps) {
  const Eigen::Isometry3d from = Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d to = Perturbed(from, {0.1, 0.05, -0.02}, 2.0);
  Eigen::Isometry3d at = from;
  int steps = 0;
  while (!(TranslationBetween(at, to) < 1e-12 && DegreesBetween(at, to) < 1e-9) && steps < 100) {
    const Eigen::Isometry3d next = StepTowards(at, to, 0.02, 0.5);
    EXPECT_LE(TranslationBetween(at, next), 0.02 + 1e-12);
    EXPECT_LE(DegreesBetween(at, next), 0.5 + 1e-9);
    at = next;
    ++steps;
  }
  EXPECT_TRUE(at.isApprox(to, 1e-9));
  EXPECT_EQ(steps, 6);  // 11.4 cm in 2 cm steps; 2 degrees would take 4
}

}  // namespace
}  // namespace paintbrush::server
