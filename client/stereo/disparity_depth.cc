#include "client/stereo/disparity_depth.h"

#include <cmath>
#include <string>

namespace paintbrush::client::stereo {

std::string DisparityDepthOptions::Check() const {
  if (!(min_disparity_px > 0) || !std::isfinite(min_disparity_px)) {
    return "min_disparity_px must be positive and finite";
  }
  if (!(max_depth_m >= 0)) return "max_depth_m must be ≥ 0";
  if (!(min_confidence >= 0 && min_confidence <= 1)) return "min_confidence must be in [0, 1]";
  return "";
}

Result<DepthImage> DepthFromDisparity(const cv::Mat& disparity, const cv::Mat& confidence,
                                      double fx_px, double baseline_m,
                                      const DisparityDepthOptions& options) {
  if (std::string error = options.Check(); !error.empty()) {
    return Status(StatusCode::kInvalidArgument, "disparity to depth: " + error);
  }
  if (!(fx_px > 0) || !(baseline_m > 0) || !std::isfinite(fx_px) || !std::isfinite(baseline_m)) {
    return Status(StatusCode::kInvalidArgument,
                  "disparity to depth: focal length and baseline must be positive and finite");
  }
  if (disparity.empty() || disparity.type() != CV_32FC1) {
    return Status(StatusCode::kInvalidArgument,
                  "disparity to depth: disparity must be a non-empty CV_32FC1 image");
  }
  if (!confidence.empty() && confidence.type() != CV_32FC1) {
    return Status(StatusCode::kInvalidArgument,
                  "disparity to depth: confidence must be CV_32FC1 or empty");
  }
  if (!confidence.empty() && confidence.size() != disparity.size()) {
    return Status(StatusCode::kInvalidFrameSize,
                  "disparity to depth: confidence and disparity sizes differ");
  }
  const double bf = baseline_m * fx_px;
  DepthImage out;
  out.depth_m.create(disparity.size(), CV_32F);
  out.confidence.create(disparity.size(), CV_32F);
  for (int v = 0; v < disparity.rows; ++v) {
    const float* d = disparity.ptr<float>(v);
    const float* c = confidence.empty() ? nullptr : confidence.ptr<float>(v);
    float* z = out.depth_m.ptr<float>(v);
    float* zc = out.confidence.ptr<float>(v);
    for (int u = 0; u < disparity.cols; ++u) {
      const float conf = c ? c[u] : 1.0f;
      const double depth = bf / d[u];
      const bool ok = std::isfinite(d[u]) && d[u] >= options.min_disparity_px &&
                      conf >= options.min_confidence &&
                      (options.max_depth_m == 0 || depth <= options.max_depth_m);
      z[u] = ok ? static_cast<float>(depth) : 0.0f;
      zc[u] = ok ? conf : 0.0f;
    }
  }
  return out;
}

Result<RgbdFrame> StereoDepthFrame(const DepthImage& depth, const cv::Mat& left_bgr,
                                   const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                                   uint64_t frame_index, int64_t stamp_ns) {
  RgbdFrame frame;
  frame.frame_index = frame_index;
  frame.stamp_ns = stamp_ns;
  frame.camera = camera;
  frame.T_W_C = T_W_C;
  frame.depth_m = depth.depth_m;
  frame.colour_bgr = left_bgr;
  if (Status s = ValidateFrame(frame); !s.ok()) return s;
  return frame;
}

}  // namespace paintbrush::client::stereo
