// The laser dot tracker on synthetic IR images (exact dot positions), the stereo pair check and
// linear triangulation, and stroke segmentation of the simulator's scripted pointer path.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "client/laser/dot_tracker.h"
#include "client/laser/stereo_laser_tracker.h"
#include "client/laser/stroke_segmenter.h"
#include "client/sim/street_simulator.h"

namespace paintbrush::client::laser {
namespace {

constexpr int kWidth = 640, kHeight = 480;
constexpr int64_t kFrameNs = 66'666'667;  // 15 Hz

// A dark IR image with sensor noise, a Gaussian dot (pixel-centre convention) and optionally a
// distractor brighter than the dot: a saturated disc, or with distractor_sigma > 0 a glow as
// blurred by the optics as the dot (a Gaussian of that σ whose core saturates).
cv::Mat IrImage(const Eigen::Vector2d* dot, double dot_peak, double sigma, uint32_t seed,
                const Eigen::Vector2d* distractor = nullptr, double distractor_radius = 3,
                double distractor_sigma = 0) {
  cv::Mat image(kHeight, kWidth, CV_32F, cv::Scalar(30));
  std::mt19937 random(seed);
  std::normal_distribution<float> noise(0.0f, 2.0f);
  for (int v = 0; v < kHeight; ++v) {
    float* row = image.ptr<float>(v);
    for (int u = 0; u < kWidth; ++u) {
      row[u] += noise(random);
      if (dot != nullptr) {
        const double r2 = (u - dot->x()) * (u - dot->x()) + (v - dot->y()) * (v - dot->y());
        if (r2 < 100 * sigma * sigma) row[u] += dot_peak * std::exp(-0.5 * r2 / (sigma * sigma));
      }
      if (distractor != nullptr) {
        const double r = std::hypot(u - distractor->x(), v - distractor->y());
        if (distractor_sigma > 0) {
          row[u] += 400 * std::exp(-0.5 * r * r / (distractor_sigma * distractor_sigma));
        } else if (r <= distractor_radius) {
          row[u] = 255;
        }
      }
    }
  }
  cv::Mat out;
  image.convertTo(out, CV_8U);
  return out;
}

TEST(LaserDotTracker, InitialisesOnlyInTheCentralRectangle) {
  DotTracker tracker;
  const Eigen::Vector2d corner(40, 40), centre(330.3, 250.6);
  DotObservation outside = tracker.Track(IrImage(&corner, 150, 1.2, 1), 0);
  EXPECT_FALSE(outside.found);
  EXPECT_EQ(tracker.state(), DotState::kIdle);
  DotObservation inside = tracker.Track(IrImage(&centre, 150, 1.2, 2), kFrameNs);
  ASSERT_TRUE(inside.found);
  EXPECT_EQ(tracker.state(), DotState::kTracking);
  EXPECT_LT((inside.pixel - centre).norm(), 0.1);
}

TEST(LaserDotTracker, FollowsFastMotionAndSurvivesABrighterDistractor) {
  DotTracker tracker;
  // Initialised in the centre, the dot sweeps right at 15 px/frame and then turns down; a
  // saturated glint, brighter than the dot, sits 14 px beside its path, inside the tracking
  // window for several frames.
  const Eigen::Vector2d glint(440, 236);
  int tracked = 0, frames = 0;
  for (int i = 0; i < 30; ++i) {
    const double t = i;
    Eigen::Vector2d dot(320 + 15 * t, 250);
    if (i > 12) dot = Eigen::Vector2d(320 + 15 * 12 + 5 * (t - 12), 250 + 12 * (t - 12));
    const cv::Mat image = IrImage(&dot, 110, 1.1, 100 + i, &glint, 3.0);
    const DotObservation obs = tracker.Track(image, i * kFrameNs);
    ++frames;
    ASSERT_TRUE(obs.found) << "frame " << i;
    EXPECT_GT((obs.pixel - glint).norm(), 5.0) << "frame " << i << " locked onto the glint";
    EXPECT_LT((obs.pixel - dot).norm(), 0.3) << "frame " << i;
    tracked += (obs.pixel - dot).norm() < 0.3;
  }
  EXPECT_EQ(tracked, frames);
}

TEST(LaserDotTracker, RedetectsNearTheLastPositionAfterTheDotFades) {
  DotTracker tracker;
  const Eigen::Vector2d a(320, 240), b(345, 232);
  ASSERT_TRUE(tracker.Track(IrImage(&a, 150, 1.2, 7), 0).found);
  // Two frames without a dot (diffraction): re-detection, nothing reported.
  EXPECT_FALSE(tracker.Track(IrImage(nullptr, 0, 1, 8), kFrameNs).found);
  EXPECT_EQ(tracker.state(), DotState::kRedetecting);
  EXPECT_FALSE(tracker.Track(IrImage(nullptr, 0, 1, 9), 2 * kFrameNs).found);
  const DotObservation back = tracker.Track(IrImage(&b, 150, 1.2, 10), 3 * kFrameNs);
  ASSERT_TRUE(back.found);
  EXPECT_TRUE(back.redetected);
  EXPECT_LT((back.pixel - b).norm(), 0.1);
}

TEST(LaserDotTracker, BrightAreaIsNotADot) {
  DotTracker tracker;
  const Eigen::Vector2d centre(320, 240);
  // A large saturated patch (the sun on a window) in the centre is never taken for the dot.
  const cv::Mat sun = IrImage(nullptr, 0, 1, 3, &centre, 25);
  EXPECT_FALSE(tracker.Track(sun, 0).found);
  EXPECT_EQ(tracker.state(), DotState::kIdle);
}

TEST(LaserDotTracker, GlintsSharperThanTheOpticsAreNotDots) {
  // Sun glints on edges: a single saturated pixel and a saturated streak one pixel wide, both
  // in the central rectangle and dot-sized. The optics blur a dot to σ ≥ 0.8 px, so neither
  // can be the dot: the idle tracker stays idle.
  cv::Mat image = IrImage(nullptr, 0, 1, 11);
  image.at<uchar>(230, 300) = 255;
  for (int v = 250; v < 253; ++v) image.at<uchar>(v, 340) = 255;
  DotTracker tracker;
  EXPECT_FALSE(tracker.Track(image, 0).found);
  EXPECT_EQ(tracker.state(), DotState::kIdle);
  // A dot of the same peak, as sharp as the optics allow, beside them: found, and only it.
  const Eigen::Vector2d dot(320.4, 240.3);
  cv::Mat with_dot = IrImage(&dot, 225, 0.8, 12);
  with_dot.at<uchar>(230, 300) = 255;
  for (int v = 250; v < 253; ++v) with_dot.at<uchar>(v, 340) = 255;
  const DotObservation obs = tracker.Track(with_dot, kFrameNs);
  ASSERT_TRUE(obs.found);
  EXPECT_LT((obs.pixel - dot).norm(), 0.3);
}

TEST(LaserDotTracker, LitPatchesWithSharpEdgesAreNotDots) {
  // Lit window panes in the IR image, dot-sized and in the central rectangle: one a plateau
  // (unsaturated), one saturated, both ending abruptly. A dot of the same size falls off as the
  // optics blur it; these do not, so the idle tracker stays idle, also while they cross the
  // tracking window of a dot it follows.
  const auto panes = [](cv::Mat image, int dx) {
    image(cv::Rect(290 + dx, 225, 14, 8)).setTo(150);
    image(cv::Rect(345 + dx, 250, 15, 7)).setTo(255);
    return image;
  };
  DotTracker idle;
  for (int k = 0; k < 3; ++k) {
    EXPECT_FALSE(idle.Track(panes(IrImage(nullptr, 0, 1, 20 + k), 4 * k), k * kFrameNs).found);
    EXPECT_EQ(idle.state(), DotState::kIdle);
  }
  // Dots as large: near (σ 5 px, saturated core) and mid-range (σ 2.5 px, unsaturated), each
  // beside the panes: found where they are.
  for (const double sigma : {5.0, 2.5}) {
    const Eigen::Vector2d dot(318.6, 262.2);
    DotTracker tracker;
    tracker.SetExpectedDepth(DotTrackerOptions{}.dot_sigma_1m_px / sigma);  // as triangulated
    const DotObservation obs =
        tracker.Track(panes(IrImage(&dot, sigma > 3 ? 400 : 180, sigma, 30), 0), 0);
    ASSERT_TRUE(obs.found) << "sigma " << sigma;
    EXPECT_LT((obs.pixel - dot).norm(), 0.3) << "sigma " << sigma;
    // The dot moves up and left while the panes slide left, the saturated one through the
    // dot's tracking window: the tracker keeps the dot, not the pane.
    for (int k = 1; k <= 4; ++k) {
      const Eigen::Vector2d moved = dot + Eigen::Vector2d(-3.0 * k, -5.0 * k);
      const DotObservation next = tracker.Track(
          panes(IrImage(&moved, sigma > 3 ? 400 : 180, sigma, 30 + k), -6 * k), k * kFrameNs);
      ASSERT_TRUE(next.found) << "sigma " << sigma << " frame " << k;
      EXPECT_LT((next.pixel - moved).norm(), 0.5) << "sigma " << sigma << " frame " << k;
    }
  }
}

TEST(LaserStereo, TriangulatesLinearlyAndRejectsEpipolarViolations) {
  PinholeCamera camera{kWidth, kHeight, 500, 500, 319.5, 239.5};
  const StereoGeometry geometry = StereoGeometry::Rectified(camera, 0.22);
  // Exact projections of a point 5 m away.
  const Eigen::Vector3d point_L(0.4, -0.2, 5.0);
  const Eigen::Vector2d left = camera.Project(point_L);
  const Eigen::Vector2d right = camera.Project(point_L - Eigen::Vector3d(0.22, 0, 0));
  EXPECT_LT(EpipolarDistancePx(geometry, left, right), 1e-9);
  EXPECT_LT((TriangulateLinear(geometry, left, right) - point_L).norm(), 1e-9);

  Result<StereoLaserTracker> tracker = StereoLaserTracker::Create(geometry);
  ASSERT_TRUE(tracker.ok()) << tracker.status().ToString();
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.translation() = Eigen::Vector3d(1, 2, 3);
  // A pair 12 px off the epipolar line (the right tracker is on something else): rejected.
  const Eigen::Vector2d wrong_right = right + Eigen::Vector2d(0, 12);
  LaserMeasurement bad =
      tracker->Track(IrImage(&left, 150, 1.0, 1), IrImage(&wrong_right, 150, 1.0, 2), T_W_C, 0);
  EXPECT_TRUE(bad.left.found);
  EXPECT_TRUE(bad.right.found);
  EXPECT_TRUE(bad.epipolar_rejected);
  EXPECT_FALSE(bad.has_point);
  EXPECT_GT(bad.epipolar_px, 10);
  // The consistent pair next: triangulated and mapped to the world with the VO pose.
  LaserMeasurement good =
      tracker->Track(IrImage(&left, 150, 1.0, 3), IrImage(&right, 150, 1.0, 4), T_W_C, kFrameNs);
  ASSERT_TRUE(good.has_point);
  EXPECT_FALSE(good.epipolar_rejected);
  EXPECT_LT((good.point_C - point_L).norm(), 0.02);  // 2 cm at 5 m from 8-bit noisy images
  EXPECT_LT((good.point_W - T_W_C * point_L).norm(), 0.02);
}

// Left and right pixels of a point in the left camera frame (rectified pair, baseline along +x).
void StereoPixels(const PinholeCamera& camera, double baseline_m, const Eigen::Vector3d& point_L,
                  Eigen::Vector2d* left, Eigen::Vector2d* right) {
  *left = camera.Project(point_L);
  *right = camera.Project(point_L - Eigen::Vector3d(baseline_m, 0, 0));
}

// A lamp-like IR source fixed in the world, saturated and brighter than the dot and blurred like
// it (so that only the pose tells it from the dot), that both cameras see (stereo-consistent),
// while the head turns: the dot sweeps past it and is then switched off.
// Returns the frames whose report was wrong: a point off the dot, or any point while it is off.
int FramesOnTheDistractor(const StereoLaserOptions& options, int* dot_frames_tracked) {
  PinholeCamera camera{kWidth, kHeight, 500, 500, 319.5, 239.5};
  const double baseline = 0.22;
  Result<StereoLaserTracker> tracker =
      StereoLaserTracker::Create(StereoGeometry::Rectified(camera, baseline), options);
  EXPECT_TRUE(tracker.ok()) << tracker.status().ToString();
  if (!tracker.ok()) return -1;
  // The lamp: 20 m ahead, right of the centre, just outside the central rectangle at first.
  const Eigen::Vector3d lamp_W(20.0 * (445 - 319.5) / 500, 20.0 * (228 - 239.5) / 500, 20.0);
  int wrong = 0;
  *dot_frames_tracked = 0;
  for (int i = 0; i < 30; ++i) {
    // The head turns left by 2 mrad a frame (the lamp drifts right by 1 px a frame).
    Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
    T_W_C.linear() = Eigen::AngleAxisd(-0.002 * i, Eigen::Vector3d::UnitY()).toRotationMatrix();
    Eigen::Vector2d lamp_left, lamp_right;
    StereoPixels(camera, baseline, T_W_C.inverse() * lamp_W, &lamp_left, &lamp_right);
    // The dot, on a wall 6 m away, starts in the centre and sweeps right at 12 px a frame,
    // passing 12 px below the lamp; it is switched off from frame 20 on.
    const bool on = i < 20;
    const Eigen::Vector2d dot_px(320 + 12.0 * i, 240);
    const Eigen::Vector3d dot_L(6.0 * (dot_px.x() - 319.5) / 500, 6.0 * (dot_px.y() - 239.5) / 500,
                                6.0);
    Eigen::Vector2d dot_left, dot_right;
    StereoPixels(camera, baseline, dot_L, &dot_left, &dot_right);
    const cv::Mat left =
        IrImage(on ? &dot_left : nullptr, 120, 1.0, 300 + 2 * i, &lamp_left, 0, 1.0);
    const cv::Mat right =
        IrImage(on ? &dot_right : nullptr, 120, 1.0, 301 + 2 * i, &lamp_right, 0, 1.0);
    const LaserMeasurement m = tracker->Track(left, right, T_W_C, i * kFrameNs);
    if (!m.has_point) continue;
    const bool on_dot =
        on && (m.left.pixel - dot_left).norm() < 1.0 && (m.right.pixel - dot_right).norm() < 1.0;
    *dot_frames_tracked += on_dot;
    wrong += !on_dot;
  }
  return wrong;
}

TEST(LaserStereo, IgnoresAWorldFixedDistractorBrighterThanTheDot) {
  int tracked = 0;
  // The tracker remembers the lamp as fixed in the world: it follows the dot past it and
  // reports nothing once the pointer is off.
  EXPECT_EQ(FramesOnTheDistractor(StereoLaserOptions{}, &tracked), 0);
  EXPECT_EQ(tracked, 20);
  // Without that memory the lamp, stereo-consistent and dot-sized, is taken for the dot once the
  // dot is gone: what the memory is for.
  StereoLaserOptions forgetful;
  forgetful.fixed_memory_s = 0;
  EXPECT_GT(FramesOnTheDistractor(forgetful, &tracked), 0);
}

TEST(LaserStrokes, ScriptedPointerPathGivesTheScriptsStrokes) {
  sim::StreetSimOptions options;
  options.seed = 2;
  auto sim = std::move(sim::StreetSimulator::Create(options)).value();
  std::mt19937 random(5);
  std::normal_distribution<double> noise(0.0, 0.005);
  StrokeSegmenter segmenter;
  // 6 periods of the script: the segmenter sees the triangulated dot (5 mm noise) when it hits.
  const double rate = options.rate_hz;
  const uint64_t frames = static_cast<uint64_t>(6 * sim::LaserScript::kPeriodS * rate);
  // What the script's segments look like to the cameras: the first and last frame of each
  // stroke in which the beam hits a surface (it may sweep over the sky in between).
  std::vector<int64_t> first_hit(6, -1), last_hit(6, -1);
  for (uint64_t i = 0; i < frames; ++i) {
    const sim::LaserTruth truth = sim->Laser(i);
    if (truth.on && truth.hit) {
      ASSERT_GE(truth.stroke, 0);
      ASSERT_LT(truth.stroke, 6);
      if (first_hit[truth.stroke] < 0) first_hit[truth.stroke] = sim->FrameStampNs(i);
      last_hit[truth.stroke] = sim->FrameStampNs(i);
      segmenter.AddPoint(
          sim->FrameStampNs(i),
          truth.point_W + Eigen::Vector3d(noise(random), noise(random), noise(random)));
    } else {
      segmenter.AddMiss(sim->FrameStampNs(i));
    }
  }
  segmenter.Flush();
  const std::vector<PointerStroke> strokes = segmenter.TakeFinished();
  ASSERT_EQ(strokes.size(), 6u);
  for (int k = 0; k < 6; ++k) {
    const sim::LaserStroke script = sim->laser_script().Stroke(k);
    EXPECT_EQ(strokes[k].start_ns, first_hit[k]) << "stroke " << k;
    EXPECT_EQ(strokes[k].end_ns, last_hit[k]) << "stroke " << k;
    EXPECT_GE(strokes[k].start_ns * 1e-9, script.start_s - 1e-6) << "stroke " << k;
    EXPECT_LE(strokes[k].end_ns * 1e-9, script.end_s + 1e-6) << "stroke " << k;
    EXPECT_EQ(strokes[k].gesture, Gesture::kStroke) << "stroke " << k;
    EXPECT_GT(strokes[k].length_m, 0.3);
  }
}

TEST(LaserStrokes, TapAndCircleGestures) {
  StrokeSegmenter segmenter;
  int64_t t = 0;
  // A tap: 0.3 s nearly still on a wall 4 m ahead.
  for (int i = 0; i < 5; ++i, t += kFrameNs) {
    segmenter.AddPoint(t, Eigen::Vector3d(4, 0.002 * i, 1.5));
  }
  for (int i = 0; i < 20; ++i, t += kFrameNs) segmenter.AddMiss(t);
  // A circle of radius 0.25 m on the same wall in 2 s.
  for (int i = 0; i <= 30; ++i, t += kFrameNs) {
    const double a = 2 * M_PI * i / 30.0;
    segmenter.AddPoint(t, Eigen::Vector3d(4, 0.25 * std::cos(a), 1.5 + 0.25 * std::sin(a)));
  }
  for (int i = 0; i < 20; ++i, t += kFrameNs) segmenter.AddMiss(t);
  // A straight swipe of 1 m.
  for (int i = 0; i <= 20; ++i, t += kFrameNs) {
    segmenter.AddPoint(t, Eigen::Vector3d(4, -0.5 + 0.05 * i, 1.2));
  }
  segmenter.Flush();
  const std::vector<PointerStroke> strokes = segmenter.TakeFinished();
  ASSERT_EQ(strokes.size(), 3u);
  EXPECT_EQ(strokes[0].gesture, Gesture::kTap);
  EXPECT_EQ(strokes[1].gesture, Gesture::kCircle);
  EXPECT_EQ(strokes[2].gesture, Gesture::kStroke);
  EXPECT_NEAR(strokes[1].length_m, 2 * M_PI * 0.25, 0.02);
  EXPECT_EQ(strokes[1].points.size(), 31u);
}

}  // namespace
}  // namespace paintbrush::client::laser
