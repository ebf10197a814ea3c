#include "server/view_render.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace paintbrush::server {

map::LabelView LabelViewFor(const map::TsdfMap& map, const map::RenderedView& rendered,
                            const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                            const semantics::ClassTable& classes, const ViewSettings& settings) {
  map::LabelViewOptions options;
  if (settings.content == proto::VIEW_CONTENT_HIGHLIGHT) {
    options.grey_unlabelled = true;
    options.alpha = 0.85f;  // strong colours stand out for low vision
    options.highlight = &settings.highlight;
    // Dimmed grey: the highlighted classes are the brightest, most saturated things in view.
    options.others_grey_scale = 0.6f;
  }
  return map::RenderLabelView(map, rendered, camera, T_W_C, ClassColoursOf(classes), options);
}

map::ClassColours ClassColoursOf(const semantics::ClassTable& classes) {
  return [&classes](semantics::ClassId id) {
    const semantics::SemanticClass* c = classes.Get(id);
    const semantics::Rgb8 rgb = c != nullptr ? c->colour : semantics::DefaultClassColour(id);
    return cv::Vec3b(rgb.b, rgb.g, rgb.r);
  };
}

std::vector<proto::ClassInfo> ClassInfos(const semantics::ClassTable& classes) {
  std::vector<proto::ClassInfo> out;
  for (const semantics::SemanticClass& c : classes.Classes()) {
    proto::ClassInfo info;
    info.set_id(c.id);
    info.set_name(c.name);
    info.set_rgb(static_cast<uint32_t>(c.colour.r) << 16 | static_cast<uint32_t>(c.colour.g) << 8 |
                 c.colour.b);
    out.push_back(std::move(info));
  }
  return out;
}

void DrawLaserCursor(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                     const std::vector<Eigen::Vector3f>& points_W, const cv::Mat& depth_m,
                     cv::Mat* bgr) {
  if (bgr == nullptr || bgr->empty() || points_W.empty()) return;
  constexpr double kOcclusionM = 0.15;
  const Eigen::Isometry3d T_C_W = T_W_C.inverse();
  for (size_t i = 0; i < points_W.size(); ++i) {
    const Eigen::Vector3d p_C = T_C_W * points_W[i].cast<double>();
    if (!(p_C.z() > 0.05)) continue;
    const Eigen::Vector2d px = camera.Project(p_C);
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    if (u < 0 || v < 0 || u >= bgr->cols || v >= bgr->rows) continue;
    if (depth_m.size() == bgr->size() && depth_m.type() == CV_32FC1) {
      const float surface = depth_m.at<float>(v, u);
      if (surface > 0 && p_C.z() > surface + kOcclusionM) continue;  // behind the surface
    }
    const bool newest = i + 1 == points_W.size();
    cv::circle(*bgr, {u, v}, newest ? 4 : 2, newest ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 0, 200),
               cv::FILLED, cv::LINE_AA);
  }
}

Result<std::string> EncodeClassIds(const cv::Mat& class_id) {
  if (class_id.empty() || class_id.type() != CV_16UC1) {
    return Status(StatusCode::kInternal, "class id image is not 16-bit");
  }
  std::vector<uint8_t> png;
  if (!cv::imencode(".png", class_id, png, {cv::IMWRITE_PNG_COMPRESSION, 1})) {
    return Status(StatusCode::kInternal, "class id PNG encoding failed");
  }
  return std::string(png.begin(), png.end());
}

}  // namespace paintbrush::server
