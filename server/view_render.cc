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
  if (ShowsHighlight(settings.content)) {
    options.grey_unlabelled = true;
    options.alpha = 0.85f;  // strong colours stand out for low vision
    options.highlight = &settings.highlight;
    // Dimmed grey: the highlighted classes are the brightest, most saturated things in view.
    options.others_grey_scale = 0.6f;
  }
  return map::RenderLabelView(map, rendered, camera, T_W_C, ClassColoursOf(classes), options);
}

bool ShowsHighlight(proto::ViewContent content) {
  return content == proto::VIEW_CONTENT_HIGHLIGHT || content == proto::VIEW_CONTENT_HIGHLIGHT_DEPTH;
}

bool ShowsLabels(proto::ViewContent content) {
  return content == proto::VIEW_CONTENT_LABELS || ShowsHighlight(content);
}

PinholeCamera CameraForMember(const PinholeCamera& camera, const ViewSettings& settings) {
  if (settings.width <= 0 || settings.height <= 0 ||
      (settings.width == camera.width && settings.height == camera.height)) {
    return camera;
  }
  return camera.Resized(settings.width, settings.height);
}

semantics::ClassId ClassAtLaser(const map::TsdfMap& map, const ViewSettings& settings) {
  if (settings.laser_points_W.empty()) return semantics::kNoClass;
  const Eigen::Vector3f newest = settings.laser_points_W.back();
  const std::vector<map::VoxelLabel> labels = map.LabelsAtPoints({&newest, 1});
  return labels.empty() ? semantics::kNoClass : labels.front().class_id;
}

float DepthBrightness(float depth_m, float near_m, float far_m) {
  if (!(depth_m > 0)) return 0.0f;
  if (!(far_m > near_m)) return depth_m <= near_m ? 1.0f : kFarBrightness;
  const float t = std::clamp((depth_m - near_m) / (far_m - near_m), 0.0f, 1.0f);
  // Square-root falloff: the middle distances, where a street's pavement and kerbs are, stay
  // well lit (0.75 half way instead of 0.58), and only the far end goes dark.
  return kFarBrightness + (1.0f - kFarBrightness) * std::sqrt(1.0f - t);
}

void ApplyDepthBrightness(const cv::Mat& depth_m, float near_m, float far_m, cv::Mat* bgr) {
  if (bgr == nullptr || bgr->size() != depth_m.size() || depth_m.type() != CV_32FC1) return;
  for (int v = 0; v < bgr->rows; ++v) {
    const float* z = depth_m.ptr<float>(v);
    cv::Vec3b* px = bgr->ptr<cv::Vec3b>(v);
    for (int u = 0; u < bgr->cols; ++u) {
      const float b = DepthBrightness(z[u], near_m, far_m);
      for (int c = 0; c < 3; ++c) px[u][c] = cv::saturate_cast<uint8_t>(px[u][c] * b);
    }
  }
}

cv::Mat DepthBrightnessImage(const cv::Mat& depth_m, float near_m, float far_m) {
  cv::Mat bgr(depth_m.size(), CV_8UC3, cv::Scalar(255, 255, 255));
  ApplyDepthBrightness(depth_m, near_m, far_m, &bgr);
  return bgr;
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

cv::Scalar ObjectMarkerColour(const std::string& label) {
  if (label == "person") return {255, 0, 255};
  if (label == "chair") return {0, 140, 255};
  if (label == "door") return {0, 200, 0};
  return {0, 230, 230};
}

namespace {

// The marker's disc on the floor as image points; empty when any of it is behind the camera.
std::vector<cv::Point> MarkerOutline(const PinholeCamera& camera, const Eigen::Isometry3d& T_C_W,
                                     const ObjectMarker& marker) {
  constexpr int kSides = 24;
  std::vector<cv::Point> outline;
  for (int k = 0; k < kSides; ++k) {
    const double a = 2.0 * M_PI * k / kSides;
    const Eigen::Vector3d p_W =
        marker.centre_W + marker.radius_m * Eigen::Vector3d(std::cos(a), std::sin(a), 0.0);
    const Eigen::Vector3d p_C = T_C_W * p_W;
    if (!(p_C.z() > 0.1)) return {};
    const Eigen::Vector2d px = camera.Project(p_C);
    outline.emplace_back(static_cast<int>(std::lround(px.x())),
                         static_cast<int>(std::lround(px.y())));
  }
  return outline;
}

}  // namespace

void DrawObjectMarkers(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                       const std::vector<ObjectMarker>& markers, const cv::Mat& depth_m,
                       cv::Mat* bgr) {
  if (bgr == nullptr || bgr->empty() || markers.empty()) return;
  constexpr double kOcclusionM = 0.3;
  const Eigen::Isometry3d T_C_W = T_W_C.inverse();
  const bool depth_ok = depth_m.size() == bgr->size() && depth_m.type() == CV_32FC1;
  std::vector<std::pair<std::vector<cv::Point>, cv::Scalar>> discs;
  for (const ObjectMarker& marker : markers) {
    const Eigen::Vector3d centre_C = T_C_W * marker.centre_W;
    if (!(centre_C.z() > 0.1)) continue;
    const Eigen::Vector2d px = camera.Project(centre_C);
    const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
    if (u < 0 || v < 0 || u >= bgr->cols || v >= bgr->rows) continue;
    if (depth_ok) {
      const float surface = depth_m.at<float>(v, u);
      if (surface > 0 && centre_C.z() > surface + kOcclusionM) continue;  // behind the surface
    }
    std::vector<cv::Point> outline = MarkerOutline(camera, T_C_W, marker);
    if (outline.empty()) continue;
    discs.emplace_back(std::move(outline),
                       marker.grey ? cv::Scalar(150, 150, 150) : ObjectMarkerColour(marker.label));
  }
  if (discs.empty()) return;
  cv::Mat filled = bgr->clone();
  for (const auto& [outline, colour] : discs)
    cv::fillConvexPoly(filled, outline, colour, cv::LINE_AA);
  cv::addWeighted(filled, 0.5, *bgr, 0.5, 0.0, *bgr);  // the floor stays visible through them
  for (const auto& [outline, colour] : discs) {
    cv::polylines(*bgr, std::vector<std::vector<cv::Point>>{outline}, true, colour, 2, cv::LINE_AA);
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
