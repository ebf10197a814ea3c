// Label views: a rendered view of the map with each surface pixel's class colour blended over the
// shaded image, from the raycast's depth (TsdfMap::Raycast) and the label grid. Plain types only:
// no OpenVDB here (labels come through TsdfMap::LabelsAtPoints), and class colours come from the
// caller (the class table lives on the semantic side).
#pragma once

#include <functional>
#include <set>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "server/map/tsdf_map.h"
#include "server/map/voxel_label.h"

namespace paintbrush::map {

struct LabelViewOptions {
  // Share of the class colour in a labelled pixel (1: the class colour alone, 0: the shading).
  float alpha = 0.6f;
  // Unlabelled surface pixels are drawn in grey (their shading's luminance, lifted off black)
  // instead of colour.
  bool grey_unlabelled = false;
  // When set, only these classes are drawn in colour; pixels of every other class are drawn in
  // grey at others_grey_scale of that grey (the highlight view).
  const std::set<ClassId>* highlight = nullptr;
  float others_grey_scale = 1.0f;
};

struct LabelView {
  cv::Mat bgr;         // CV_8UC3: the blended image; black where the raycast saw no surface
  cv::Mat class_id;    // CV_16UC1: class id per pixel, 0 where unlabelled or no surface
  cv::Mat provenance;  // CV_8UC1: Provenance per pixel
  double labelled_fraction = 0;  // of the surface pixels
};

// The colour (B, G, R) a class is drawn in.
using ClassColours = std::function<cv::Vec3b(ClassId)>;

// `view` is TsdfMap::Raycast(camera, T_W_C, ...) of `map`; `class_bgr` is asked once per class id
// in view. Thread safety: as TsdfMap's const methods.
LabelView RenderLabelView(const TsdfMap& map, const RenderedView& view, const PinholeCamera& camera,
                          const Eigen::Isometry3d& T_W_C, const ClassColours& class_bgr,
                          const LabelViewOptions& options = {});

}  // namespace paintbrush::map
