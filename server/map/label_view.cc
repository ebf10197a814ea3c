// RenderLabelView: unprojects each raycast hit, looks its label up, blends the class colour.
#include "server/map/label_view.h"

#include <algorithm>
#include <optional>
#include <vector>

namespace paintbrush::map {
namespace {

// The grey of black shading: greys span kGreyFloor..255 over the shading's luminance 0..255.
constexpr float kGreyFloor = 96.0f;

}  // namespace

LabelView RenderLabelView(const TsdfMap& map, const RenderedView& view, const PinholeCamera& camera,
                          const Eigen::Isometry3d& T_W_C, const ClassColours& class_bgr,
                          const LabelViewOptions& options) {
  LabelView out;
  const int width = camera.width, height = camera.height;
  out.bgr = cv::Mat(height, width, CV_8UC3, cv::Scalar(0, 0, 0));
  out.class_id = cv::Mat(height, width, CV_16UC1, cv::Scalar(0));
  out.provenance = cv::Mat(height, width, CV_8UC1, cv::Scalar(0));
  if (view.depth_m.rows != height || view.depth_m.cols != width) return out;
  const bool has_shading = view.shaded_bgr.rows == height && view.shaded_bgr.cols == width &&
                           view.shaded_bgr.type() == CV_8UC3;
  // 1. The world point of every surface pixel, then all labels in one batch.
  std::vector<Eigen::Vector3f> points_W;
  std::vector<int> pixels;
  points_W.reserve(static_cast<size_t>(width) * height / 2);
  const Eigen::Isometry3f T = T_W_C.cast<float>();
  for (int v = 0; v < height; ++v) {
    const float* depth = view.depth_m.ptr<float>(v);
    for (int u = 0; u < width; ++u) {
      if (!(depth[u] > 0)) continue;
      points_W.push_back(T * camera.Unproject(u, v, depth[u]).cast<float>());
      pixels.push_back(v * width + u);
    }
  }
  const std::vector<VoxelLabel> labels = map.LabelsAtPoints(points_W);
  // 2. Blend. Class colours are looked up once per class id.
  std::vector<std::optional<cv::Vec3b>> palette;
  const auto colour_of = [&](ClassId id) {
    if (id >= palette.size()) palette.resize(id + 1);
    if (!palette[id]) palette[id] = class_bgr(id);
    return *palette[id];
  };
  const float alpha = std::clamp(options.alpha, 0.0f, 1.0f);
  size_t labelled = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    const int v = pixels[i] / width, u = pixels[i] % width;
    const cv::Vec3b shade =
        has_shading ? view.shaded_bgr.at<cv::Vec3b>(v, u) : cv::Vec3b(200, 200, 200);
    cv::Vec3b& px = out.bgr.at<cv::Vec3b>(v, u);
    const VoxelLabel& label = labels[i];
    // Greys are lifted off black: a dark fused colour (asphalt, a shadowed facade) still reads
    // as a surface, which a low-vision reader of the highlight view needs more than its texture.
    const auto grey = [&](float scale) {
      const float luminance = 0.114f * shade[0] + 0.587f * shade[1] + 0.299f * shade[2];
      const uint8_t g = cv::saturate_cast<uint8_t>(
          scale * (kGreyFloor + (1.0f - kGreyFloor / 255.0f) * luminance));
      return cv::Vec3b(g, g, g);
    };
    if (label.class_id == kNoClass) {
      px = options.grey_unlabelled ? grey(1.0f) : shade;
      continue;
    }
    ++labelled;
    out.class_id.at<uint16_t>(v, u) = label.class_id;
    out.provenance.at<uint8_t>(v, u) = static_cast<uint8_t>(label.provenance);
    if (options.highlight != nullptr && options.highlight->count(label.class_id) == 0) {
      px = grey(options.others_grey_scale);
      continue;
    }
    const cv::Vec3b colour = colour_of(label.class_id);
    for (int c = 0; c < 3; ++c) {
      px[c] = cv::saturate_cast<uint8_t>(alpha * colour[c] + (1.0f - alpha) * shade[c]);
    }
  }
  out.labelled_fraction =
      pixels.empty() ? 0.0 : static_cast<double>(labelled) / static_cast<double>(pixels.size());
  return out;
}

}  // namespace paintbrush::map
