// Visual odometry against exact ground truth: views of the simulated street rendered at known
// poses (exact depth), a blank image that must be reported lost, and recovery afterwards.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "client/sim/street_simulator.h"
#include "client/vo/visual_odometry.h"

namespace paintbrush::client::vo {
namespace {

struct View {
  cv::Mat grey, depth_m;
};

class VoTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    sim::StreetSimOptions options;
    options.seed = 1;
    sim_ = std::move(sim::StreetSimulator::Create(options)).value().release();
  }
  static void TearDownTestSuite() {
    delete sim_;
    sim_ = nullptr;
  }

  static View Render(const Eigen::Isometry3d& T_W_C) {
    const sim::ViewRender render =
        sim_->world().Render(sim_->rig().camera(), T_W_C, sim::RenderParts{true, false});
    View view;
    cv::cvtColor(render.colour_bgr, view.grey, cv::COLOR_BGR2GRAY);
    view.depth_m = render.depth_m;
    return view;
  }
  static Eigen::Isometry3d StartPose() { return sim_->rig().LeftPose(sim_->RigPose(30)); }

  static double AngleDeg(const Eigen::Matrix3d& R) {
    return Eigen::AngleAxisd(R).angle() * 180.0 / M_PI;
  }

  static sim::StreetSimulator* sim_;
};

sim::StreetSimulator* VoTest::sim_ = nullptr;

// Exact depth gives near-exact motion: the matched corners alone are 3.4 mm off here (aliased
// texture, patches across depth edges); the full-resolution photometric + depth refinement on the
// inliers brings it within 1 mm.
TEST_F(VoTest, RecoversKnownSyntheticMotion) {
  auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
  const Eigen::Isometry3d T_W_A = StartPose();
  vo->Reset(T_W_A);
  // A step of a walk: 6 cm forward and sideways, a turn of 1.5° about a tilted axis.
  Eigen::Isometry3d T_A_B = Eigen::Isometry3d::Identity();
  T_A_B.linear() = Eigen::AngleAxisd(1.5 * M_PI / 180, Eigen::Vector3d(0.2, 1.0, 0.1).normalized())
                       .toRotationMatrix();
  T_A_B.translation() = Eigen::Vector3d(0.02, -0.01, 0.06);
  const View a = Render(T_W_A), b = Render(T_W_A * T_A_B);

  Result<VoEstimate> first = vo->Track(a.grey, a.depth_m, 1000);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_FALSE(first->lost);
  EXPECT_TRUE(first->keyframe);
  Result<VoEstimate> second = vo->Track(b.grey, b.depth_m, 2000);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  ASSERT_FALSE(second->lost);
  EXPECT_GT(second->inliers, 100);
  EXPECT_GT(second->quality, 0.5);
  const Eigen::Isometry3d error = T_A_B.inverse() * second->T_prev_C;
  RecordProperty("translation_error_um", std::to_string(1e6 * error.translation().norm()));
  RecordProperty("rotation_error_mdeg", std::to_string(1e3 * AngleDeg(error.linear())));
  EXPECT_LT(error.translation().norm(), 0.001) << error.translation().transpose();
  EXPECT_LT(AngleDeg(error.linear()), 0.05);
  const Eigen::Isometry3d world_error = (T_W_A * T_A_B).inverse() * second->T_W_C;
  EXPECT_LT(world_error.translation().norm(), 0.001);
}

// The same step from views spread along the walk (other streets, trees, parked cars, façades).
TEST_F(VoTest, RecoversKnownSyntheticMotionAlongTheWalk) {
  Eigen::Isometry3d T_A_B = Eigen::Isometry3d::Identity();
  T_A_B.linear() = Eigen::AngleAxisd(1.0 * M_PI / 180, Eigen::Vector3d(-0.1, 1.0, 0.2).normalized())
                       .toRotationMatrix();
  T_A_B.translation() = Eigen::Vector3d(-0.015, 0.005, 0.08);
  for (const uint64_t index : {150u, 400u, 700u, 1000u, 1300u, 1600u}) {
    SCOPED_TRACE("view at walk frame " + std::to_string(index));
    auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
    const Eigen::Isometry3d T_W_A = sim_->rig().LeftPose(sim_->RigPose(index));
    vo->Reset(T_W_A);
    const View a = Render(T_W_A), b = Render(T_W_A * T_A_B);
    ASSERT_FALSE(vo->Track(a.grey, a.depth_m, 1000)->lost);
    Result<VoEstimate> second = vo->Track(b.grey, b.depth_m, 2000);
    ASSERT_TRUE(second.ok()) << second.status().ToString();
    ASSERT_FALSE(second->lost);
    const Eigen::Isometry3d error = T_A_B.inverse() * second->T_prev_C;
    RecordProperty("translation_error_um_at_" + std::to_string(index),
                   std::to_string(1e6 * error.translation().norm()));
    EXPECT_LT(error.translation().norm(), 0.001) << error.translation().transpose();
    EXPECT_LT(AngleDeg(error.linear()), 0.05);
  }
}

TEST_F(VoTest, BlankImageIsReportedLostAndTrackingRecovers) {
  auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
  const Eigen::Isometry3d T_W_A = StartPose();
  vo->Reset(T_W_A);
  const View a = Render(T_W_A);
  ASSERT_FALSE(vo->Track(a.grey, a.depth_m, 1)->lost);

  // A blank frame (lens covered): no features, no guess.
  const cv::Mat blank(a.grey.size(), CV_8UC1, cv::Scalar(120));
  const cv::Mat blank_depth(a.grey.size(), CV_32FC1, cv::Scalar(2.0f));
  Result<VoEstimate> lost = vo->Track(blank, blank_depth, 2);
  ASSERT_TRUE(lost.ok());
  EXPECT_TRUE(lost->lost);
  EXPECT_EQ(lost->inliers, 0);
  EXPECT_EQ(lost->quality, 0);
  // The last registered pose, not an extrapolation.
  EXPECT_EQ((lost->T_W_C.translation() - T_W_A.translation()).norm(), 0.0);
  EXPECT_LT(AngleDeg(lost->T_W_C.linear().transpose() * T_W_A.linear()), 1e-6);

  // The view comes back a little moved: registered against the keyframe again.
  Eigen::Isometry3d T_A_B = Eigen::Isometry3d::Identity();
  T_A_B.translation() = Eigen::Vector3d(0.0, 0.0, 0.04);
  const View b = Render(T_W_A * T_A_B);
  Result<VoEstimate> back = vo->Track(b.grey, b.depth_m, 3);
  ASSERT_TRUE(back.ok());
  EXPECT_FALSE(back->lost);
  // Recovery is the point here; the precision is RecoversKnownSyntheticMotion's.
  EXPECT_LT(((T_W_A * T_A_B).inverse() * back->T_W_C).translation().norm(), 0.005);
}

TEST_F(VoTest, BlankFirstFrameIsLost) {
  auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
  const PinholeCamera camera = sim_->rig().camera();
  const cv::Mat blank(camera.height, camera.width, CV_8UC1, cv::Scalar(0));
  const cv::Mat depth(camera.height, camera.width, CV_32FC1, cv::Scalar(0.0f));
  Result<VoEstimate> estimate = vo->Track(blank, depth, 5);
  ASSERT_TRUE(estimate.ok());
  EXPECT_TRUE(estimate->lost);
  EXPECT_EQ(estimate->features, 0);
}

TEST_F(VoTest, RejectsBadInput) {
  auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
  const cv::Mat small(10, 10, CV_8UC1, cv::Scalar(0));
  const cv::Mat small_depth(10, 10, CV_32FC1, cv::Scalar(0.0f));
  EXPECT_EQ(vo->Track(small, small_depth, 1).status().code(), StatusCode::kInvalidFrameSize);
  VoOptions options;
  options.min_inliers = 1;
  EXPECT_EQ(VisualOdometry::Create(sim_->rig().camera(), options).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(VoTest, FollowsTheWalkWithSmallDrift) {
  // Two seconds of the walk at 15 Hz with exact depth: the end pose within 1 % of the distance.
  auto vo = std::move(VisualOdometry::Create(sim_->rig().camera())).value();
  constexpr uint64_t kFirst = 100, kFrames = 30;
  const Eigen::Isometry3d T_W_0 = sim_->rig().LeftPose(sim_->RigPose(kFirst));
  vo->Reset(T_W_0);
  double distance = 0;
  Eigen::Isometry3d last = T_W_0, estimate = T_W_0;
  for (uint64_t i = kFirst; i < kFirst + kFrames; ++i) {
    const RgbdFrame frame = sim_->LeftRgbd(i);
    cv::Mat grey;
    cv::cvtColor(frame.colour_bgr, grey, cv::COLOR_BGR2GRAY);
    Result<VoEstimate> e = vo->Track(grey, frame.depth_m, frame.stamp_ns);
    ASSERT_TRUE(e.ok());
    ASSERT_FALSE(e->lost) << "frame " << i;
    distance += (frame.T_W_C.translation() - last.translation()).norm();
    last = frame.T_W_C;
    estimate = e->T_W_C;
  }
  const double drift = (estimate.translation() - last.translation()).norm();
  EXPECT_LT(drift, 0.01 * distance) << "drift " << drift << " m over " << distance << " m";
}

}  // namespace
}  // namespace paintbrush::client::vo
