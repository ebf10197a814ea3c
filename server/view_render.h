// What the server draws into a client's view beyond the raycast: class colours (label views), the
// highlight view for the visually impaired user (chosen classes in colour, the rest grey) and the
// brush cursor (the client's latest laser dots). Plain types; the map is read through TsdfMap.
#pragma once

#include <set>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"
#include "common/status.h"
#include "proto/view.pb.h"
#include "server/map/label_view.h"
#include "server/map/tsdf_map.h"
#include "server/semantics/label_store.h"

namespace paintbrush::server {

// One client's choice of view content, copied out of the server's client table per render.
struct ViewSettings {
  proto::ViewContent content = proto::VIEW_CONTENT_COLOUR;
  std::set<semantics::ClassId> highlight;       // for the highlight contents
  bool highlight_at_laser = false;              // highlight the class under the newest dot
  float near_m = 0.5f, far_m = 10.0f;           // depth-to-brightness range
  int width = 0, height = 0;                    // the member's resolution; 0: as requested
  double max_rate_hz = 0;                       // views per second at most; 0: no limit
  std::vector<Eigen::Vector3f> laser_points_W;  // the cursor, newest last
};

// True for the contents that need the label layer (class colours, the highlights).
bool ShowsLabels(proto::ViewContent content);
bool ShowsHighlight(proto::ViewContent content);

// `camera` scaled to the member's resolution (settings.width x height), or as it is.
PinholeCamera CameraForMember(const PinholeCamera& camera, const ViewSettings& settings);

// The class of the labelled surface at the newest laser dot (kNoClass: none, or no dot).
// Thread safety: as TsdfMap's const methods.
semantics::ClassId ClassAtLaser(const map::TsdfMap& map, const ViewSettings& settings);

// Depth to brightness for low vision: 1 at near_m and nearer, falling as the square root of the
// remaining range to kFarBrightness at far_m and beyond; 0 where there is no surface (depth 0).
inline constexpr float kFarBrightness = 0.15f;
float DepthBrightness(float depth_m, float near_m, float far_m);

// Multiplies each pixel of `bgr` by DepthBrightness of its depth (CV_32FC1, same size).
void ApplyDepthBrightness(const cv::Mat& depth_m, float near_m, float far_m, cv::Mat* bgr);

// The grey depth-to-brightness image (CV_8UC3): 255 * DepthBrightness per pixel.
cv::Mat DepthBrightnessImage(const cv::Mat& depth_m, float near_m, float far_m);

// The label view of `rendered` for VIEW_CONTENT_LABELS (every class coloured) or the highlight
// contents (classes in settings.highlight coloured, every other surface pixel grey).
// Thread safety: as TsdfMap's const methods.
map::LabelView LabelViewFor(const map::TsdfMap& map, const map::RenderedView& rendered,
                            const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                            const semantics::ClassTable& classes, const ViewSettings& settings);

// The colour each class is drawn in: its own, or DefaultClassColour for an id the table does not
// hold. Refers to `classes`, which must outlive it.
map::ClassColours ClassColoursOf(const semantics::ClassTable& classes);

// The live classes for a view's or the stats' legend.
std::vector<proto::ClassInfo> ClassInfos(const semantics::ClassTable& classes);

// Draws each laser point that is in front of the camera and not hidden behind the surface (its
// depth within 0.15 m of `depth_m`, or no surface there) as a red dot, the newest largest.
void DrawLaserCursor(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                     const std::vector<Eigen::Vector3f>& points_W, const cv::Mat& depth_m,
                     cv::Mat* bgr);

// One object of the layer as a view draws it: a disc on the floor of the object's size.
struct ObjectMarker {
  std::string label;
  Eigen::Vector3d centre_W = Eigen::Vector3d::Zero();  // on the floor
  double radius_m = 0.3;
  bool grey = false;  // a highlight view that does not highlight the object's class
};

// Draws each marker in front of the camera and not hidden behind the surface (its centre's depth
// within 0.3 m of `depth_m`, or no surface there) as a filled disc on the floor in its class's
// colour (ObjectMarkerColour), outlined; grey markers in grey.
void DrawObjectMarkers(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                       const std::vector<ObjectMarker>& markers, const cv::Mat& depth_m,
                       cv::Mat* bgr);
// BGR colour of a class's markers: person magenta, chair orange, door green, others yellow.
cv::Scalar ObjectMarkerColour(const std::string& label);

// Class ids (CV_16UC1) as a 16-bit PNG.
Result<std::string> EncodeClassIds(const cv::Mat& class_id);

}  // namespace paintbrush::server
