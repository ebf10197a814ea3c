#include "common/objects/detector_options.h"

#include <cmath>
#include <cstdlib>

#include "common/options.h"

namespace paintbrush::objects {
namespace {

// The paper's Table 2, plus the choices it leaves open (see proto/objects_options.proto).
constexpr char kDefaultsText[] = R"pb(
  height {
    label: "person"
    horizontal_resolution_deg: 0.1
    s1_m: 0.25
    ls_height_m: 0.50
    s2_m: 0.10
    hs_height_m: 0.65
    ls_min_width_m: 0.05
    ls_max_width_m: 0.25
    hs_min_width_m: 0.15
    hs_max_width_m: 0.65
    cluster_max_gap_m: 0.15
    leg_match_radius_m: 0.25
    min_leg_clusters: 1
    centre_depth_offset_m: 0.15
    max_range_m: 15
    leg_pair_max_width_m: 0.45
    trunk_min_top_m: 1.2
    leg_max_gap_rings: 1.25
    trunk_merge_gap_m: 0.3
    leg_core_top_m: 0.6
    hidden_legs: true
    trunk_core_bottom_m: 1.0
  }
  angle {
    label: "chair"
    reference_distance_m: 2.3
    distance_tolerance_m: 0.3
    dynamic_distance: false
    leg_min_width_m: 0.005
    leg_max_width_m: 0.15
    back_min_width_m: 0.05
    back_max_width_m: 0.55
    leg_angle_deg: -5
    back_angle_deg: 9
    top_angle_deg: 15
    angle_tolerance_deg: 0.5
    horizontal_resolution_deg: 0.1
    cluster_max_gap_m: 0.10
    match_radius_m: 0.5
    top_check_radius_m: 0.15
    max_range_m: 6
    back_to_centre_m: 0.2
    yield_to_label: "person"
    yield_radius_m: 0.3
  }
  depth {
    label: "door"
    horizontal_resolution_deg: 0.1
    cluster_max_gap_m: 0.50
    min_width_m: 0.92
    max_width_m: 0.98
    bottom_height_m: 0.10
    top_height_m: 2.00
    max_range_m: 6
    min_depth_behind_m: 0.5
    jamb_min_height_m: 1.05
    jamb_min_length_m: 0.8
    min_view_angle_deg: 15
  }
  parallel: true
  layer {
    moving_labels: "person"
    merge_radius_m: 0.3
    min_hits: 3
    track_gate_m: 0.8
    track_timeout_s: 1.0
    seat_label: "chair"
    hit_gain: 0.3
    miss_decay: 0.15
    min_confidence: 0.25
    opening_labels: "door"
    view_min_range_m: 0.8
    view_max_range_m: 5
    min_spacing_m: 0.5
  }
)pb";

const proto::ObjectsOptions& Defaults() {
  static const proto::ObjectsOptions defaults = [] {
    proto::ObjectsOptions o;
    if (!MergeOptionsText(kDefaultsText, "built-in object detector defaults", &o).ok()) {
      std::abort();  // a bug in the constant above, caught by every test
    }
    return o;
  }();
  return defaults;
}

// Each entry of `given` on top of `fallback`; `fallback` alone when `given` is empty.
template <typename Entry, typename List>
void CompleteList(const List& given, const Entry& fallback, List* out) {
  out->Clear();
  if (given.empty()) {
    *out->Add() = fallback;
    return;
  }
  for (const Entry& e : given) {
    Entry* complete = out->Add();
    *complete = fallback;
    complete->MergeFrom(e);
  }
}

Status Bad(const std::string& entry, const std::string& field, const std::string& why) {
  return {StatusCode::kInvalidArgument, "objects option " + entry + "." + field + " " + why};
}

bool Positive(double v) { return std::isfinite(v) && v > 0; }
bool Resolution(double v) { return std::isfinite(v) && v >= 0.01 && v <= 10; }

Status ValidateHeight(const proto::HeightSegmentationOptions& o, const std::string& e) {
  if (o.label().empty()) return Bad(e, "label", "must not be empty");
  if (!Resolution(o.horizontal_resolution_deg()))
    return Bad(e, "horizontal_resolution_deg", "must be in [0.01, 10]");
  if (!(std::isfinite(o.s1_m()) && o.s1_m() >= 0)) return Bad(e, "s1_m", "must be >= 0");
  if (!(std::isfinite(o.s2_m()) && o.s2_m() >= 0)) return Bad(e, "s2_m", "must be >= 0");
  if (!Positive(o.ls_height_m())) return Bad(e, "ls_height_m", "must be > 0");
  if (!Positive(o.hs_height_m())) return Bad(e, "hs_height_m", "must be > 0");
  if (!(o.ls_min_width_m() >= 0 && o.ls_min_width_m() <= o.ls_max_width_m()))
    return Bad(e, "ls_min_width_m", "must be in [0, ls_max_width_m]");
  if (!(o.hs_min_width_m() >= 0 && o.hs_min_width_m() <= o.hs_max_width_m()))
    return Bad(e, "hs_min_width_m", "must be in [0, hs_max_width_m]");
  if (!Positive(o.cluster_max_gap_m())) return Bad(e, "cluster_max_gap_m", "must be > 0");
  if (!Positive(o.leg_match_radius_m())) return Bad(e, "leg_match_radius_m", "must be > 0");
  if (!(std::isfinite(o.leg_pair_max_width_m()) && o.leg_pair_max_width_m() >= 0))
    return Bad(e, "leg_pair_max_width_m", "must be >= 0");
  if (!(std::isfinite(o.trunk_min_top_m()) && o.trunk_min_top_m() >= 0))
    return Bad(e, "trunk_min_top_m", "must be >= 0");
  if (!(std::isfinite(o.leg_max_gap_rings()) && o.leg_max_gap_rings() >= 0))
    return Bad(e, "leg_max_gap_rings", "must be >= 0");
  if (!(std::isfinite(o.trunk_merge_gap_m()) && o.trunk_merge_gap_m() >= 0))
    return Bad(e, "trunk_merge_gap_m", "must be >= 0");
  if (!(std::isfinite(o.leg_core_top_m()) && o.leg_core_top_m() >= 0))
    return Bad(e, "leg_core_top_m", "must be >= 0");
  if (!(std::isfinite(o.trunk_core_bottom_m()) && o.trunk_core_bottom_m() >= 0))
    return Bad(e, "trunk_core_bottom_m", "must be >= 0");
  if (o.min_leg_clusters() < 1 || o.min_leg_clusters() > 2)
    return Bad(e, "min_leg_clusters", "must be 1 or 2");
  if (!(std::isfinite(o.centre_depth_offset_m()) && o.centre_depth_offset_m() >= 0))
    return Bad(e, "centre_depth_offset_m", "must be >= 0");
  if (!Positive(o.max_range_m())) return Bad(e, "max_range_m", "must be > 0");
  return Status::Ok();
}

Status ValidateAngle(const proto::AngleSegmentationOptions& o, const std::string& e) {
  if (o.label().empty()) return Bad(e, "label", "must not be empty");
  if (!Positive(o.reference_distance_m())) return Bad(e, "reference_distance_m", "must be > 0");
  if (!(std::isfinite(o.distance_tolerance_m()) && o.distance_tolerance_m() >= 0))
    return Bad(e, "distance_tolerance_m", "must be >= 0");
  if (!(o.leg_min_width_m() >= 0 && o.leg_min_width_m() <= o.leg_max_width_m()))
    return Bad(e, "leg_min_width_m", "must be in [0, leg_max_width_m]");
  if (!(o.back_min_width_m() >= 0 && o.back_min_width_m() <= o.back_max_width_m()))
    return Bad(e, "back_min_width_m", "must be in [0, back_max_width_m]");
  for (const auto& [name, v] : {std::pair{"leg_angle_deg", o.leg_angle_deg()},
                                {"back_angle_deg", o.back_angle_deg()},
                                {"top_angle_deg", o.top_angle_deg()}}) {
    if (!(std::isfinite(v) && std::abs(v) < 89)) return Bad(e, name, "must be in (-89, 89)");
  }
  if (!(o.leg_angle_deg() < o.back_angle_deg() && o.back_angle_deg() < o.top_angle_deg()))
    return Bad(e, "back_angle_deg", "must lie between leg_angle_deg and top_angle_deg");
  if (!(std::isfinite(o.angle_tolerance_deg()) && o.angle_tolerance_deg() >= 0))
    return Bad(e, "angle_tolerance_deg", "must be >= 0");
  if (!Resolution(o.horizontal_resolution_deg()))
    return Bad(e, "horizontal_resolution_deg", "must be in [0.01, 10]");
  if (!Positive(o.cluster_max_gap_m())) return Bad(e, "cluster_max_gap_m", "must be > 0");
  if (!Positive(o.match_radius_m())) return Bad(e, "match_radius_m", "must be > 0");
  if (!Positive(o.top_check_radius_m())) return Bad(e, "top_check_radius_m", "must be > 0");
  if (!Positive(o.max_range_m())) return Bad(e, "max_range_m", "must be > 0");
  if (!(std::isfinite(o.back_to_centre_m()) && o.back_to_centre_m() >= 0))
    return Bad(e, "back_to_centre_m", "must be >= 0");
  if (!(std::isfinite(o.yield_radius_m()) && o.yield_radius_m() >= 0))
    return Bad(e, "yield_radius_m", "must be >= 0");
  return Status::Ok();
}

Status ValidateDepth(const proto::DepthSegmentationOptions& o, const std::string& e) {
  if (o.label().empty()) return Bad(e, "label", "must not be empty");
  if (!Resolution(o.horizontal_resolution_deg()))
    return Bad(e, "horizontal_resolution_deg", "must be in [0.01, 10]");
  if (!Positive(o.cluster_max_gap_m())) return Bad(e, "cluster_max_gap_m", "must be > 0");
  if (!(Positive(o.min_width_m()) && o.min_width_m() <= o.max_width_m()))
    return Bad(e, "min_width_m", "must be in (0, max_width_m]");
  if (!(std::isfinite(o.jamb_min_height_m()) && o.jamb_min_height_m() >= 0))
    return Bad(e, "jamb_min_height_m", "must be >= 0");
  if (!(std::isfinite(o.min_view_angle_deg()) && o.min_view_angle_deg() >= 0 &&
        o.min_view_angle_deg() < 90))
    return Bad(e, "min_view_angle_deg", "must be in [0, 90)");
  if (!(std::isfinite(o.jamb_min_length_m()) && o.jamb_min_length_m() >= 0))
    return Bad(e, "jamb_min_length_m", "must be >= 0");
  if (!(std::isfinite(o.min_depth_behind_m()) && o.min_depth_behind_m() >= 0))
    return Bad(e, "min_depth_behind_m", "must be >= 0");
  if (!(std::isfinite(o.bottom_height_m()) && o.bottom_height_m() < o.top_height_m()))
    return Bad(e, "bottom_height_m", "must be below top_height_m");
  if (!Positive(o.max_range_m())) return Bad(e, "max_range_m", "must be > 0");
  return Status::Ok();
}

}  // namespace

proto::HeightSegmentationOptions DefaultHeightSegmentationOptions() { return Defaults().height(0); }
proto::AngleSegmentationOptions DefaultAngleSegmentationOptions() { return Defaults().angle(0); }
proto::DepthSegmentationOptions DefaultDepthSegmentationOptions() { return Defaults().depth(0); }
proto::ObjectsOptions DefaultObjectsOptions() { return Defaults(); }

proto::ObjectsOptions CompleteObjectsOptions(const proto::ObjectsOptions& options) {
  proto::ObjectsOptions out;
  CompleteList(options.height(), Defaults().height(0), out.mutable_height());
  CompleteList(options.angle(), Defaults().angle(0), out.mutable_angle());
  CompleteList(options.depth(), Defaults().depth(0), out.mutable_depth());
  out.set_parallel(options.has_parallel() ? options.parallel() : Defaults().parallel());
  *out.mutable_layer() = Defaults().layer();
  if (!options.layer().moving_labels().empty()) out.mutable_layer()->clear_moving_labels();
  if (!options.layer().opening_labels().empty()) out.mutable_layer()->clear_opening_labels();
  out.mutable_layer()->MergeFrom(options.layer());
  return out;
}

Result<proto::ObjectsOptions> LoadObjectsOptions(const std::string& path) {
  proto::ObjectsOptions given;
  if (Status s = MergeOptionsFile(path, &given); !s.ok()) return s;
  proto::ObjectsOptions complete = CompleteObjectsOptions(given);
  if (Status s = ValidateObjectsOptions(complete); !s.ok()) return s;
  return complete;
}

namespace {

Status ValidateLayer(const proto::ObjectLayerOptions& o) {
  if (!Positive(o.merge_radius_m())) return Bad("layer", "merge_radius_m", "must be > 0");
  if (o.min_hits() < 1) return Bad("layer", "min_hits", "must be >= 1");
  if (!Positive(o.track_gate_m())) return Bad("layer", "track_gate_m", "must be > 0");
  if (!Positive(o.track_timeout_s())) return Bad("layer", "track_timeout_s", "must be > 0");
  if (!(o.hit_gain() > 0 && o.hit_gain() <= 1))
    return Bad("layer", "hit_gain", "must be in (0, 1]");
  if (!(o.miss_decay() >= 0 && o.miss_decay() < 1))
    return Bad("layer", "miss_decay", "must be in [0, 1)");
  if (!(o.min_confidence() >= 0 && o.min_confidence() <= 1))
    return Bad("layer", "min_confidence", "must be in [0, 1]");
  if (!(o.view_min_range_m() >= 0 && o.view_min_range_m() < o.view_max_range_m()))
    return Bad("layer", "view_min_range_m", "must be in [0, view_max_range_m)");
  if (!(std::isfinite(o.min_spacing_m()) && o.min_spacing_m() >= 0))
    return Bad("layer", "min_spacing_m", "must be >= 0");
  return Status::Ok();
}

}  // namespace

Status ValidateObjectsOptions(const proto::ObjectsOptions& o) {
  if (o.has_layer()) {
    if (Status s = ValidateLayer(o.layer()); !s.ok()) return s;
  }
  for (int i = 0; i < o.height_size(); ++i) {
    if (Status s = ValidateHeight(o.height(i), "height[" + std::to_string(i) + "]"); !s.ok())
      return s;
  }
  for (int i = 0; i < o.angle_size(); ++i) {
    if (Status s = ValidateAngle(o.angle(i), "angle[" + std::to_string(i) + "]"); !s.ok()) return s;
  }
  for (int i = 0; i < o.depth_size(); ++i) {
    if (Status s = ValidateDepth(o.depth(i), "depth[" + std::to_string(i) + "]"); !s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace paintbrush::objects
