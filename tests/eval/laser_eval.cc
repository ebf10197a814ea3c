// Eval suite "laser": the stereo laser tracker (client/laser) on simulated sequences with fast
// pointer motion. Each sequence walks the street of its seed (the world's sun-lit facades,
// specular glints and lamps are the IR distractors, plus sensor noise); the helper presses the
// pointer for 3 s in every 4 s, starts each stroke in the central rectangle (the protocol of the
// tracker) and then sweeps it fast (peak ≈ 0.8–1.1 rad/s, up to ≈ 25–35 px per frame at 15 Hz,
// over ±0.2 rad) in a Lissajous pattern over the scene, rendered with StereoRig::TraceLaser and
// Render at 640×480.
// The left camera's pose is the ground truth (this suite measures the tracker, not VO).
//   laser_tracked_percent: of the frames where the dot is visible in both cameras, those with a
//     triangulated point whose two dots are within 2 px of the truth.
//   laser_false_percent: of all frames, those with a triangulated point that is not the dot
//     (no dot visible, or more than 2 px off in either camera); also given per reported frame.
//   laser_triangulation_cm_at_5m: median 3D error of tracked frames whose dot is 4.5–5.5 m away.
// Breakdown (frame counts): laser_missed_frames (dot visible in both cameras, no point),
// laser_wrong_frames (visible, a point off the dot), laser_false_unseen_frames (a point while
// the dot is off, on the sky, or hidden from a camera). Frames where the dot is hidden from
// either camera count neither as tracked nor as misses (nothing can triangulate them), but any
// point reported in them is false.
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "client/laser/stereo_laser_tracker.h"
#include "client/sim/street_simulator.h"
#include "common/stage_timer.h"
#include "tests/bench/percentile.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

struct SequenceSpec {
  uint32_t seed;
  uint64_t first_frame;
};
constexpr SequenceSpec kSequences[] = {{1, 40}, {2, 400}, {3, 900}};
constexpr int kStrokesPerSequence = 6;
constexpr double kStrokePeriodS = 4.0, kStrokeOnS = 3.0, kHoldS = 0.4;

// The frame counts and errors of all sequences.
struct LaserTally {
  uint64_t frames = 0, visible = 0, tracked = 0, reported = 0, false_reports = 0, rejected = 0;
  uint64_t missed = 0, wrong = 0, false_unseen = 0;
  std::vector<double> error_cm_5m, error_cm_all, laser_ms;
};

// One stroke's sweep: a Lissajous pattern of the pointer's angles from the optical axis.
struct Sweep {
  double phase_x = 0, phase_y = 0, freq_x = 0.55, freq_y = 0.8, amp_x = 0.35, amp_y = 0.22;
};

Sweep RandomSweep(std::mt19937* random, std::uniform_real_distribution<double>* uniform) {
  Sweep sweep;
  sweep.phase_x = 2 * M_PI * (*uniform)(*random);
  sweep.phase_y = 2 * M_PI * (*uniform)(*random);
  sweep.freq_x = 0.6 + 0.3 * (*uniform)(*random);
  sweep.freq_y = 0.8 + 0.4 * (*uniform)(*random);
  sweep.amp_x = 0.14 + 0.06 * (*uniform)(*random);
  sweep.amp_y = 0.08 + 0.04 * (*uniform)(*random);
  return sweep;
}

// Where the pointer aims `tau` s into its stroke: held in the centre, then swept (angles from
// the optical axis, continuous at kHoldS), 10 m out.
Eigen::Vector3d AimOf(const Sweep& sweep, double tau, const client::sim::StereoRig& rig,
                      const Eigen::Isometry3d& T_W_H) {
  const double s = std::max(0.0, tau - kHoldS);
  const double ax = sweep.amp_x * (std::sin(2 * M_PI * sweep.freq_x * s + sweep.phase_x) -
                                   std::sin(sweep.phase_x));
  const double ay = sweep.amp_y * (std::sin(2 * M_PI * sweep.freq_y * s + sweep.phase_y) -
                                   std::sin(sweep.phase_y));
  const Eigen::Vector3d d_H = Eigen::Vector3d(std::tan(ax), std::tan(ay), 1.0).normalized();
  return rig.PointerOrigin(T_W_H) + T_W_H.linear() * (10.0 * d_H);
}

// One tracked frame against the truth.
void Score(const client::laser::LaserMeasurement& m, const client::sim::LaserTruth& truth,
           const client::sim::SimFrame& frame, LaserTally* t) {
  ++t->frames;
  const bool is_visible = truth.on && truth.hit && truth.visible[0] && truth.visible[1];
  const bool on_dot = m.has_point && is_visible && (m.left.pixel - truth.pixel[0]).norm() <= 2.0 &&
                      (m.right.pixel - truth.pixel[1]).norm() <= 2.0;
  t->visible += is_visible;
  t->tracked += on_dot;
  t->reported += m.has_point;
  t->false_reports += m.has_point && !on_dot;
  t->rejected += m.epipolar_rejected;
  t->missed += is_visible && !m.has_point;
  t->wrong += is_visible && m.has_point && !on_dot;
  t->false_unseen += !is_visible && m.has_point;
  if (on_dot) {
    const Eigen::Vector3d truth_C = frame.T_W_C.inverse() * truth.point_W;
    const double error_cm = 100.0 * (m.point_C - truth_C).norm();
    t->error_cm_all.push_back(error_cm);
    if (truth_C.z() >= 4.5 && truth_C.z() <= 5.5) t->error_cm_5m.push_back(error_cm);
  }
}

// One sequence: the street of its seed, kStrokesPerSequence strokes, every frame tracked.
Status RunSequence(const SequenceSpec& spec, LaserTally* tally) {
  client::sim::StreetSimOptions options;
  options.seed = spec.seed;
  Result<std::unique_ptr<client::sim::StreetSimulator>> sim =
      client::sim::StreetSimulator::Create(options);
  if (!sim.ok()) return sim.status();
  const client::sim::StereoRig& rig = (*sim)->rig();
  Result<client::laser::StereoLaserTracker> tracker = client::laser::StereoLaserTracker::Create(
      client::laser::StereoGeometry::Rectified(rig.camera(), options.rig.baseline_m));
  if (!tracker.ok()) return tracker.status();
  std::mt19937 random(spec.seed * 7919u);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const uint64_t count =
      static_cast<uint64_t>(kStrokesPerSequence * kStrokePeriodS * options.rate_hz);
  Sweep sweep;
  int stroke = -1;
  for (uint64_t n = 0; n < count; ++n) {
    const uint64_t i = spec.first_frame + n;
    const double t = static_cast<double>(n) / options.rate_hz;
    const int k = static_cast<int>(t / kStrokePeriodS);
    const double tau = t - k * kStrokePeriodS;
    if (k != stroke) {  // a new stroke: its own sweep
      stroke = k;
      sweep = RandomSweep(&random, &uniform);
    }
    const Eigen::Isometry3d T_W_H = (*sim)->RigPose(i);
    client::sim::LaserTruth truth;
    truth.on = tau < kStrokeOnS;
    truth.stroke = truth.on ? k : -1;
    Eigen::Vector3d aim_W = Eigen::Vector3d::Zero();
    if (truth.on) aim_W = AimOf(sweep, tau, rig, T_W_H);
    rig.TraceLaser(T_W_H, truth.on ? &aim_W : nullptr, &truth);
    const client::sim::SimFrame frame = rig.Render(i, (*sim)->FrameStampNs(i), T_W_H, truth);

    Stopwatch watch;
    const client::laser::LaserMeasurement m =
        tracker->Track(frame.ir_left, frame.ir_right, frame.T_W_C, frame.stamp_ns);
    tally->laser_ms.push_back(watch.ElapsedMs());
    Score(m, truth, frame, tally);
  }
  Progress("laser: seed %u: %lu frames so far, %lu visible, %lu tracked, %lu false\n", spec.seed,
           tally->frames, tally->visible, tally->tracked, tally->false_reports);
  return Status::Ok();
}

Result<Metrics> RunLaserEval(const SuiteOptions&) {
  LaserTally t;
  for (const SequenceSpec& spec : kSequences) {
    if (Status s = RunSequence(spec, &t); !s.ok()) return s;
  }
  const double median_ms = Percentile(&t.laser_ms, 0.5);
  const double n_5m = static_cast<double>(t.error_cm_5m.size());
  return Metrics{
      {"laser_tracked_percent", t.visible > 0 ? 100.0 * t.tracked / t.visible : NAN},
      {"laser_false_percent", 100.0 * t.false_reports / t.frames},
      {"laser_false_of_reported_percent",
       t.reported > 0 ? 100.0 * t.false_reports / t.reported : 0.0},
      {"laser_triangulation_cm_at_5m", Percentile(&t.error_cm_5m, 0.5)},
      {"laser_triangulation_cm_at_5m_p90", Percentile(&t.error_cm_5m, 0.9)},
      {"laser_triangulation_samples_at_5m", n_5m},
      {"laser_triangulation_cm_median_all", Percentile(&t.error_cm_all, 0.5)},
      {"laser_epipolar_rejected_frames", static_cast<double>(t.rejected)},
      {"laser_missed_frames", static_cast<double>(t.missed)},
      {"laser_wrong_frames", static_cast<double>(t.wrong)},
      {"laser_false_unseen_frames", static_cast<double>(t.false_unseen)},
      {"laser_visible_frames", static_cast<double>(t.visible)},
      {"frames", static_cast<double>(t.frames)},
      {"laser_ms_median", median_ms},
  };
}

}  // namespace

Suite LaserEvalSuite() {
  return {"laser",
          "laser dot tracker: tracked/false frames and triangulation at 5 m on simulated "
          "fast-pointer sequences with the street's IR distractors (640×480, GT poses)",
          {},
          RunLaserEval};
}

}  // namespace paintbrush::bench
