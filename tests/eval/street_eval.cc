// Eval suite "street": the map of the helper's 1 500-frame walk of seed 1 as the glasses build it
// (stereo depth and VO pose at 640×480, tests/bench/glasses_walk.h, cached on disk), scored
// against the simulator's exact depth. Every kTruthEvery-th frame, once it is fused, the map is
// raycast at the true pose (street_view_*: what the map holds) and at the VO pose (street_user_
// view_*: what the user sees), each against the exact depth at the true pose, over the pixels
// whose true surface is within kEvalRangeM:
//  - hit_percent: pixels where the view has a surface;
//  - within_8cm_percent: of those hit, the depth within 8 cm of the truth;
//  - depth_err_cm_median: the median |view − truth| of those hit;
//  - floating_percent: of all such pixels, the view's surface more than 12 cm in front of the
//    truth (fragments floating in free space, or a surface grown towards the camera).
// vo_stereo_end_drift_percent / vo_stereo_drift_percent: the walk's VO drift (as eval vo).
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "tests/bench/glasses_walk.h"
#include "tests/bench/map_inputs.h"
#include "tests/bench/percentile.h"
#include "tests/eval/eval_suites.h"
#include "tests/eval/walk_drift.h"

namespace paintbrush::bench {
namespace {

constexpr double kEvalRangeM = 10.0;  // pixels whose true surface is this near
constexpr double kWithinM = 0.08;     // "within 8 cm"
constexpr double kFloatingM = 0.12;   // a view surface this far in front of the truth floats
constexpr double kSegmentM = 100.0;   // drift segments, as eval vo
constexpr double kBinM = 1e-4;        // error histogram: 0.1 mm bins ...
constexpr int kBins = 20000;          // ... up to 2 m, then one bin for the rest

// A view's depth against the truth, accumulated over the walk.
struct ViewScore {
  uint64_t pixels = 0, hit = 0, within = 0, floating = 0;
  std::vector<uint64_t> error_bins = std::vector<uint64_t>(kBins + 1, 0);

  void Add(const cv::Mat& view_depth, const cv::Mat& truth_depth) {
    for (int v = 0; v < truth_depth.rows; ++v) {
      const float* truth = truth_depth.ptr<float>(v);
      const float* view = view_depth.ptr<float>(v);
      for (int u = 0; u < truth_depth.cols; ++u) {
        if (!(truth[u] > 0.0f && truth[u] <= kEvalRangeM)) continue;
        ++pixels;
        if (!(view[u] > 0.0f)) continue;
        ++hit;
        const double error = std::abs(static_cast<double>(view[u]) - truth[u]);
        within += error <= kWithinM;
        floating += view[u] < truth[u] - kFloatingM;
        ++error_bins[std::min<size_t>(kBins, static_cast<size_t>(error / kBinM))];
      }
    }
  }
  // The median error's bin centre, in cm.
  double MedianErrorCm() const {
    uint64_t seen = 0;
    for (size_t b = 0; b < error_bins.size(); ++b) {
      seen += error_bins[b];
      if (2 * seen >= hit && hit > 0) return 100.0 * (static_cast<double>(b) + 0.5) * kBinM;
    }
    return NAN;
  }
  void AppendTo(const std::string& prefix, Metrics* metrics) const {
    const auto percent = [](uint64_t part, uint64_t whole) {
      return whole > 0 ? 100.0 * static_cast<double>(part) / static_cast<double>(whole) : NAN;
    };
    metrics->push_back({prefix + "hit_percent", percent(hit, pixels)});
    metrics->push_back({prefix + "within_8cm_percent", percent(within, hit)});
    metrics->push_back({prefix + "depth_err_cm_median", MedianErrorCm()});
    metrics->push_back({prefix + "floating_percent", percent(floating, pixels)});
  }
};

// The glasses' stereo depth against the exact depth, as disparity (the stereo's own unit):
// median |d − d_true| by range, the share of pixels with depth, and how strongly disparities
// lock to whole pixels (the share whose fraction lies within 0.1 px of an integer; 0.2 when
// sub-pixel disparities are spread evenly, 1 when every one is whole: terraces in depth).
struct StereoScore {
  static constexpr double kRangesM[3] = {5.0, 10.0, 20.0};
  std::vector<float> errors[3];
  uint64_t truth_pixels = 0, with_depth = 0, locked = 0, subpixel = 0;

  void Add(const cv::Mat& stereo_depth, const cv::Mat& truth_depth, double fb) {
    for (int v = 0; v < truth_depth.rows; v += 2) {
      const float* truth = truth_depth.ptr<float>(v);
      const float* stereo = stereo_depth.ptr<float>(v);
      for (int u = 0; u < truth_depth.cols; u += 2) {
        if (!(truth[u] > 0.0f && truth[u] <= kRangesM[2])) continue;
        ++truth_pixels;
        if (!(stereo[u] > 0.0f)) continue;
        ++with_depth;
        const double d = fb / stereo[u];
        const double fraction = d - std::floor(d);
        locked += fraction < 0.1 || fraction > 0.9;
        ++subpixel;
        const int range = truth[u] <= kRangesM[0] ? 0 : truth[u] <= kRangesM[1] ? 1 : 2;
        errors[range].push_back(static_cast<float>(std::abs(d - fb / truth[u])));
      }
    }
  }
  void AppendTo(Metrics* metrics) {
    const char* names[3] = {"street_stereo_disp_err_px_median_0_5m",
                            "street_stereo_disp_err_px_median_5_10m",
                            "street_stereo_disp_err_px_median_10_20m"};
    for (int r = 0; r < 3; ++r) metrics->push_back({names[r], Percentile(&errors[r], 0.5)});
    metrics->push_back({"street_stereo_depth_percent",
                        truth_pixels > 0 ? 100.0 * with_depth / truth_pixels : NAN});
    metrics->push_back(
        {"street_stereo_integer_locking", subpixel > 0 ? 1.0 * locked / subpixel : NAN});
  }
};

Result<Metrics> RunStreetEval(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Result<std::unique_ptr<GlassesWalk>> walk = GlassesWalk::Open();
  if (!walk.ok()) return walk.status();
  Progress("street: %s\n", (*walk)->describe().c_str());
  ConfigureForWalk(**walk, &*map_options);

  map::TsdfMap map(*map_options);
  const map::RaycastOptions raycast_options;
  ViewScore at_truth, at_estimate;
  StereoScore stereo;
  int views = 0;
  for (int i = 0; i < (*walk)->size(); ++i) {
    Result<GlassesWalkFrame> frame = (*walk)->Frame(i);
    if (!frame.ok()) return frame.status();
    if (!frame->lost) map.Fuse(frame->frame);
    if (frame->truth_depth_m.empty()) continue;
    const PinholeCamera& camera = frame->frame.camera;
    stereo.Add(frame->frame.depth_m, frame->truth_depth_m, camera.fx * (*walk)->baseline_m());
    at_truth.Add(map.Raycast(camera, frame->T_W_C_truth, raycast_options).depth_m,
                 frame->truth_depth_m);
    at_estimate.Add(map.Raycast(camera, frame->frame.T_W_C, raycast_options).depth_m,
                    frame->truth_depth_m);
    ++views;
    if (i % 100 == 0) {
      Progress("street: frame %d, %.0f m, hit %.1f %%, within 8 cm %.1f %% (true pose)\n", i,
               frame->walked_m, 100.0 * at_truth.hit / std::max<uint64_t>(1, at_truth.pixels),
               100.0 * at_truth.within / std::max<uint64_t>(1, at_truth.hit));
    }
  }
  const WalkDrift drift =
      DriftOf((*walk)->true_poses(), (*walk)->estimated_poses(), (*walk)->walked_m(), kSegmentM);
  Metrics metrics;
  at_truth.AppendTo("street_view_", &metrics);
  at_estimate.AppendTo("street_user_view_", &metrics);
  metrics.push_back({"vo_stereo_end_drift_percent", drift.end_drift_percent});
  metrics.push_back({"vo_stereo_drift_percent", drift.drift_percent});
  stereo.AppendTo(&metrics);
  metrics.push_back({"street_walk_m", (*walk)->walked_m().back()});
  metrics.push_back({"street_views", static_cast<double>(views)});
  metrics.push_back({"street_view_pixels", static_cast<double>(at_truth.pixels)});
  return metrics;
}

}  // namespace

Suite StreetEvalSuite() {
  return {"street",
          "the map of the glasses' 1500-frame street walk (stereo depth, VO pose, 640×480) "
          "raycast every 10th frame at the true and the VO pose against the exact depth",
          {"threads"},
          RunStreetEval};
}

}  // namespace paintbrush::bench
