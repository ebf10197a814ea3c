// Eval suite "stereo": the support-point matcher (client/stereo/support_stereo.h) against ground
// truth and against OpenCV's StereoSGBM in the same run.
//  - Middlebury tsukuba and venus: bad-2.0 and bad-1.0 over every pixel with known ground truth,
//    missing output counted as bad, and density (valid output over all pixels).
//  - SGBM (3-way, block 5, P1 = 8·cn·5², P2 = 32·cn·5², colour input as OpenCV's sample) on the
//    same pairs; time ratio ours / SGBM with one thread each, interleaved repetitions (median),
//    on a 640×480 pair of the simulated street; our median time there with two threads.
//  - Simulated street: bad-2.0 overall and inside textureless patches, without and with laser
//    strokes traced (StereoRig::TraceLaser) over those patches.
// With --left/--right/--gt/--gt-scale: that one pair only.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "client/datasets/middlebury.h"
#include "client/sim/street_simulator.h"
#include "client/sim/world.h"
#include "client/stereo/support_stereo.h"
#include "tests/bench/percentile.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

using client::stereo::LaserPoint;
using client::stereo::LaserPrior;
using client::stereo::SupportStereo;
using client::stereo::SupportStereoOptions;

constexpr int kTimingRepeats = 9;
// The street's near wall reaches about 71 px of disparity.
constexpr int kSimDisparities = 80;

struct Score {
  double bad2 = 0, bad1 = 0, density = 0;
};

// `disparity` CV_32F, negative or non-finite = missing; `truth` CV_32F with NaN unknown (or
// `mask` selecting the pixels to score when given).
Score ScoreDisparity(const cv::Mat& disparity, const cv::Mat& truth, const cv::Mat& mask = {}) {
  double known = 0, bad2 = 0, bad1 = 0, valid = 0;
  for (int v = 0; v < truth.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    const float* t = truth.ptr<float>(v);
    const uint8_t* m = mask.empty() ? nullptr : mask.ptr<uint8_t>(v);
    for (int u = 0; u < truth.cols; ++u) {
      const bool ok = std::isfinite(d[u]) && d[u] >= 0;
      valid += ok;
      if (!std::isfinite(t[u]) || (m != nullptr && !m[u])) continue;
      ++known;
      const float error = ok ? std::abs(d[u] - t[u]) : INFINITY;
      bad2 += error > 2.0f;
      bad1 += error > 1.0f;
    }
  }
  Score s;
  s.bad2 = known > 0 ? 100.0 * bad2 / known : NAN;
  s.bad1 = known > 0 ? 100.0 * bad1 / known : NAN;
  s.density = 100.0 * valid / (static_cast<double>(truth.rows) * truth.cols);
  return s;
}

// Disparity range for a pair: the ground truth's maximum with a margin, in SGBM's steps of 16.
int NumDisparities(const cv::Mat& truth) {
  double max_d = 0;
  for (auto it = truth.begin<float>(); it != truth.end<float>(); ++it) {
    if (std::isfinite(*it)) max_d = std::max(max_d, static_cast<double>(*it));
  }
  return std::max(16, static_cast<int>(std::ceil((max_d + 2) / 16.0)) * 16);
}

cv::Ptr<cv::StereoSGBM> MakeSgbm(int num_disparities, int channels) {
  constexpr int kBlock = 5;
  return cv::StereoSGBM::create(0, num_disparities, kBlock, 8 * channels * kBlock * kBlock,
                                32 * channels * kBlock * kBlock, 1, 0, 10, 100, 32,
                                cv::StereoSGBM::MODE_SGBM_3WAY);
}

cv::Mat SgbmDisparity(const cv::StereoSGBM& sgbm, const cv::Mat& left, const cv::Mat& right) {
  cv::Mat fixed, out;
  const_cast<cv::StereoSGBM&>(sgbm).compute(left, right, fixed);
  fixed.convertTo(out, CV_32F, 1.0 / 16);  // invalid: (minDisparity − 1)·16 → −1
  return out;
}

double NowMs() {
  using Clock = std::chrono::steady_clock;
  return std::chrono::duration<double, std::milli>(Clock::now().time_since_epoch()).count();
}

struct Timing {
  double ratio = 0;       // median over repetitions of ours / SGBM, one thread each
  double ours_ms = 0;     // median, one thread
  double sgbm_ms = 0;     // median, one thread
  double ours_2t_ms = 0;  // median, two threads
};

// Interleaved repetitions so that load from other processes hits both alike.
Result<Timing> TimePair(const SupportStereo& stereo, const cv::StereoSGBM& sgbm,
                        const cv::Mat& left_grey, const cv::Mat& right_grey,
                        const cv::Mat& left_bgr, const cv::Mat& right_bgr) {
  const int threads_before = cv::getNumThreads();
  std::vector<double> ratios, ours, theirs, ours2;
  cv::setNumThreads(1);
  for (int r = 0; r < kTimingRepeats; ++r) {
    double t0 = NowMs();
    Result<client::stereo::StereoResult> result = stereo.Compute(left_grey, right_grey);
    const double t_ours = NowMs() - t0;
    if (!result.ok()) {
      cv::setNumThreads(threads_before);
      return result.status();
    }
    t0 = NowMs();
    const cv::Mat d = SgbmDisparity(sgbm, left_bgr, right_bgr);
    const double t_sgbm = NowMs() - t0;
    ours.push_back(t_ours);
    theirs.push_back(t_sgbm);
    ratios.push_back(t_ours / t_sgbm);
  }
  // Both cores, in a loop of its own (switching the thread count per call costs a pool restart).
  cv::setNumThreads(2);
  for (int r = 0; r < kTimingRepeats; ++r) {
    const double t0 = NowMs();
    Result<client::stereo::StereoResult> result = stereo.Compute(left_grey, right_grey);
    ours2.push_back(NowMs() - t0);
  }
  cv::setNumThreads(threads_before);
  Timing t;
  t.ratio = Percentile(&ratios, 0.5);
  t.ours_ms = Percentile(&ours, 0.5);
  t.sgbm_ms = Percentile(&theirs, 0.5);
  t.ours_2t_ms = Percentile(&ours2, 0.5);
  return t;
}

struct PairEval {
  Score ours, sgbm;
  Timing timing;
};

Result<PairEval> EvaluatePair(const client::StereoPair& pair, bool time_it) {
  SupportStereoOptions options;
  const int num_disparities = NumDisparities(pair.disparity_gt);
  options.disp_max = std::min(num_disparities - 1, pair.left.cols - 1);
  Result<SupportStereo> stereo = SupportStereo::Create(options);
  if (!stereo.ok()) return stereo.status();
  cv::Mat left_grey, right_grey;
  cv::cvtColor(pair.left, left_grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(pair.right, right_grey, cv::COLOR_BGR2GRAY);
  Result<client::stereo::StereoResult> ours = stereo->Compute(left_grey, right_grey);
  if (!ours.ok()) return ours.status();
  const cv::Ptr<cv::StereoSGBM> sgbm = MakeSgbm(num_disparities, pair.left.channels());
  PairEval eval;
  eval.ours = ScoreDisparity(ours->disparity, pair.disparity_gt);
  eval.sgbm = ScoreDisparity(SgbmDisparity(*sgbm, pair.left, pair.right), pair.disparity_gt);
  Progress(
      "stereo: %s %dx%d, %d disparities: bad2 %.2f %% (SGBM %.2f %%), bad1 %.2f %% (SGBM %.2f %%), "
      "density %.1f %%\n",
      pair.name.c_str(), pair.left.cols, pair.left.rows, num_disparities, eval.ours.bad2,
      eval.sgbm.bad2, eval.ours.bad1, eval.sgbm.bad1, eval.ours.density);
  if (time_it) {
    Result<Timing> timing = TimePair(*stereo, *sgbm, left_grey, right_grey, pair.left, pair.right);
    if (!timing.ok()) return timing.status();
    eval.timing = *timing;
    Progress(
        "stereo: %s time ours %.1f ms, SGBM %.1f ms (1 thread), ratio %.2f; ours 2 threads %.1f "
        "ms\n",
        pair.name.c_str(), eval.timing.ours_ms, eval.timing.sgbm_ms, eval.timing.ratio,
        eval.timing.ours_2t_ms);
  }
  return eval;
}

// ---- Simulated street ----

struct SimEval {
  double bad2 = 0, textureless_no_laser = 0, textureless_laser = 0;
  int laser_points = 0;
  Timing timing;
};

// GT disparity f·b / z (NaN for the sky).
cv::Mat SimDisparity(const client::sim::SimFrame& frame) {
  cv::Mat truth(frame.depth_m.size(), CV_32F);
  const double fb = frame.camera.fx * frame.baseline_m;
  for (int v = 0; v < truth.rows; ++v) {
    const float* z = frame.depth_m.ptr<float>(v);
    float* d = truth.ptr<float>(v);
    for (int u = 0; u < truth.cols; ++u) d[u] = z[u] > 0 ? static_cast<float>(fb / z[u]) : NAN;
  }
  return truth;
}

// Laser strokes over the textureless pixels: horizontal strokes every `row_step` rows of the
// patch's bounding box, a dot every `col_step` pixels, each aimed at the textureless surface
// point seen there and traced through the rig (so that the dots are where the rig sees them).
LaserPrior LaserStrokes(const client::sim::StreetSimulator& sim, uint64_t i,
                        const client::sim::SimFrame& frame, const cv::Mat& textureless) {
  LaserPrior laser;
  const cv::Rect box = cv::boundingRect(textureless);
  const int row_step = std::max(6, box.height / 6), col_step = std::max(6, box.width / 12);
  const Eigen::Isometry3d T_W_H = sim.RigPose(i);
  for (int v = box.y + row_step / 2; v < box.y + box.height; v += row_step) {
    for (int u = box.x + col_step / 2; u < box.x + box.width; u += col_step) {
      if (!textureless.at<uint8_t>(v, u)) continue;
      const float z = frame.depth_m.at<float>(v, u);
      if (!(z > 0)) continue;
      const Eigen::Vector3d aim_W = frame.T_W_C * frame.camera.Unproject(u, v, z);
      client::sim::LaserTruth truth;
      truth.on = true;
      sim.rig().TraceLaser(T_W_H, &aim_W, &truth);
      if (!truth.hit || !truth.visible[0] || !truth.visible[1]) continue;
      laser.points.push_back({static_cast<float>(truth.pixel[0].x()),
                              static_cast<float>(truth.pixel[0].y()),
                              static_cast<float>(truth.pixel[0].x() - truth.pixel[1].x())});
    }
  }
  return laser;
}

Result<SimEval> EvaluateSim() {
  Result<std::unique_ptr<client::sim::StreetSimulator>> sim =
      client::sim::StreetSimulator::Create(client::sim::StreetSimOptions{});
  if (!sim.ok()) return sim.status();
  // The frame with the most textureless pixels among a sample of the walk.
  uint64_t best_i = 0;
  int best_count = -1;
  for (uint64_t i = 0; i < 600; i += 30) {
    const client::sim::SimFrame frame = (*sim)->Frame(i);
    cv::Mat textureless = (frame.hard_mask & client::sim::kMaskTextureless) & (frame.depth_m > 0);
    const int count = cv::countNonZero(textureless);
    if (count > best_count) {
      best_count = count;
      best_i = i;
    }
  }
  const client::sim::SimFrame frame = (*sim)->Frame(best_i);
  cv::Mat textureless = (frame.hard_mask & client::sim::kMaskTextureless);
  textureless = textureless > 0;
  const cv::Mat truth = SimDisparity(frame);
  Progress("stereo: sim frame %llu, %d textureless pixels\n",
           static_cast<unsigned long long>(best_i), cv::countNonZero(textureless));

  SupportStereoOptions options;
  options.disp_max = kSimDisparities - 1;
  Result<SupportStereo> stereo = SupportStereo::Create(options);
  if (!stereo.ok()) return stereo.status();
  cv::Mat left, right;
  cv::cvtColor(frame.left_bgr, left, cv::COLOR_BGR2GRAY);
  cv::cvtColor(frame.right_bgr, right, cv::COLOR_BGR2GRAY);
  Result<client::stereo::StereoResult> plain = stereo->Compute(left, right);
  if (!plain.ok()) return plain.status();
  const LaserPrior laser = LaserStrokes(**sim, best_i, frame, textureless);
  Result<client::stereo::StereoResult> with_laser = stereo->Compute(left, right, &laser);
  if (!with_laser.ok()) return with_laser.status();

  SimEval eval;
  eval.laser_points = static_cast<int>(laser.points.size());
  eval.bad2 = ScoreDisparity(plain->disparity, truth).bad2;
  eval.textureless_no_laser = ScoreDisparity(plain->disparity, truth, textureless).bad2;
  eval.textureless_laser = ScoreDisparity(with_laser->disparity, truth, textureless).bad2;
  const cv::Mat sgbm_d =
      SgbmDisparity(*MakeSgbm(kSimDisparities, 3), frame.left_bgr, frame.right_bgr);
  Progress(
      "stereo: sim bad2 %.2f %% (SGBM %.2f %%); textureless bad2 %.2f %% without laser, "
      "%.2f %% with %d laser dots (%d components, %d support points removed)\n",
      eval.bad2, ScoreDisparity(sgbm_d, truth).bad2, eval.textureless_no_laser,
      eval.textureless_laser, eval.laser_points, with_laser->laser_components,
      with_laser->removed_by_laser_hull);
  Result<Timing> timing = TimePair(*stereo, *MakeSgbm(kSimDisparities, 3), left, right,
                                   frame.left_bgr, frame.right_bgr);
  if (!timing.ok()) return timing.status();
  eval.timing = *timing;
  Progress(
      "stereo: 640x480 time ours %.1f ms, SGBM %.1f ms (1 thread), ratio %.2f; ours 2 "
      "threads %.1f ms\n",
      eval.timing.ours_ms, eval.timing.sgbm_ms, eval.timing.ratio, eval.timing.ours_2t_ms);
  return eval;
}

Result<Metrics> RunStereoEval(const SuiteOptions& options) {
  const bool one_pair = !options.left.empty() || !options.right.empty() || !options.gt.empty();
  if (one_pair) {
    if (options.left.empty() || options.right.empty() || options.gt.empty()) {
      return Status(StatusCode::kInvalidArgument, "--left, --right and --gt go together");
    }
    Result<client::StereoPair> pair = client::ReadMiddleburyPair(
        DataPath(options.left), DataPath(options.right), DataPath(options.gt), options.gt_scale);
    if (!pair.ok()) return pair.status();
    Result<PairEval> eval = EvaluatePair(*pair, true);
    if (!eval.ok()) return eval.status();
    return Metrics{{"bad2", eval->ours.bad2},
                   {"bad1", eval->ours.bad1},
                   {"density", eval->ours.density},
                   {"sgbm_bad2", eval->sgbm.bad2},
                   {"time_ratio_vs_sgbm", eval->timing.ratio},
                   {"ms_median", eval->timing.ours_2t_ms}};
  }
  Metrics metrics;
  Score scores[2], sgbm[2];
  const char* names[2] = {"tsukuba", "venus"};
  for (int k = 0; k < 2; ++k) {
    Result<client::StereoPair> pair = client::ReadMiddlebury(names[k]);
    if (!pair.ok()) return pair.status();
    Result<PairEval> eval = EvaluatePair(*pair, false);
    if (!eval.ok()) return eval.status();
    scores[k] = eval->ours;
    sgbm[k] = eval->sgbm;
  }
  Result<SimEval> sim = EvaluateSim();
  if (!sim.ok()) return sim.status();
  return Metrics{{"tsukuba_bad2", scores[0].bad2},
                 {"venus_bad2", scores[1].bad2},
                 {"tsukuba_bad1", scores[0].bad1},
                 {"venus_bad1", scores[1].bad1},
                 {"density", 0.5 * (scores[0].density + scores[1].density)},
                 {"sgbm_tsukuba_bad2", sgbm[0].bad2},
                 {"sgbm_venus_bad2", sgbm[1].bad2},
                 {"time_ratio_vs_sgbm", sim->timing.ratio},
                 {"ms_640x480_median", sim->timing.ours_2t_ms},
                 {"sgbm_ms_640x480_single_thread", sim->timing.sgbm_ms},
                 {"sim_bad2", sim->bad2},
                 {"sim_textureless_bad2_no_laser", sim->textureless_no_laser},
                 {"sim_textureless_bad2_laser", sim->textureless_laser}};
}

}  // namespace

Suite StereoEvalSuite() {
  return {"stereo",
          "support-point stereo vs ground truth and StereoSGBM (Middlebury, simulated street)",
          {"left", "right", "gt", "gt-scale"},
          RunStereoEval};
}

}  // namespace paintbrush::bench
