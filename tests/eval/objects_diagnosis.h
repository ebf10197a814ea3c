// The objects eval's diagnosis (PAINTBRUSH_OBJECTS_DIAGNOSE set): the missed and false people
// and doors and the false chairs of tests/eval/objects_eval.cc by cause, and the final layer's
// false static objects, on stderr.
#pragma once

#include <Eigen/Geometry>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "common/objects/depth_segmentation.h"
#include "common/objects/height_segmentation.h"
#include "common/objects/level_cloud.h"
#include "server/objects/object_layer.h"
#include "tests/bench/suite.h"
#include "tests/eval/objects_eval_truth.h"

namespace paintbrush::bench::objects_eval {

// Where object i of the office stands on the floor: a door's opening centre, else its centre.
inline Eigen::Vector2d GroundCentre(const sim::OfficeScene& scene, size_t i) {
  const sim::WorldObject& o = scene.world.objects()[i];
  return o.class_id == sim::kOfficeDoor ? scene.info[i].door_opening_centre_W
                                        : Eigen::Vector2d(o.centre_W.head<2>());
}

// Counts of detections or misses by cause.
using CauseTally = std::map<std::string, int>;

// Prints a tally under its title on stderr.
inline void PrintTally(const char* title, const CauseTally& tally) {
  Progress("objects diagnosis, %s:\n", title);
  for (const auto& [cause, n] : tally) Progress("  %-40s %d\n", cause.c_str(), n);
}

// Adds to *tally, by cause_of(p), each of `found` farther than kMatchM from every true object.
template <typename CauseOf>
void TallyFalse(const std::vector<Truth>& truths, const std::vector<Eigen::Vector2d>& found,
                CauseOf cause_of, CauseTally* tally) {
  std::vector<Eigen::Vector2d> all;
  for (const Truth& t : truths) all.push_back(t.centre_W);
  for (const Eigen::Vector2d& p : found) {
    if (NearestDistance(all, p) > kMatchM) ++(*tally)[cause_of(p)];
  }
}

// The diagnosis of the people detector (PAINTBRUSH_OBJECTS_DIAGNOSE set): each eligible person
// missed and each false person named by one cause, first match wins, printed on stderr at the end.
// Misses: a detection 30–60 cm off (position); fewer than 2 (legs) or 3 (trunk) of the person's
// returns nearest in their 0.1° step of the section (hidden); else the first relaxed option of
// the detector that finds them. False people: the nearest true object within 60 cm, chairs by
// range band (the trunk-top check's reach), else "elsewhere".
class PeopleDiagnosis {
 public:
  static std::optional<PeopleDiagnosis> Create(const proto::HeightSegmentationOptions& base) {
    if (std::getenv("PAINTBRUSH_OBJECTS_DIAGNOSE") == nullptr) return std::nullopt;
    PeopleDiagnosis d;
    d.base_ = base;
    const auto relax = [&](const char* name, auto change) {
      proto::HeightSegmentationOptions o = base;
      change(&o);
      d.relaxed_.emplace_back(name, *objects::HeightSegmentation::Create(o));
    };
    using O = proto::HeightSegmentationOptions;
    relax("traversable map", [](O*) {});  // the detector as configured, run without the map
    relax("leg pair wider than leg_pair_max", [](O* o) { o->set_leg_pair_max_width_m(1.0); });
    relax("leg narrower than LSmin", [](O* o) { o->set_ls_min_width_m(0.005); });
    relax("trunk wider than HSmax", [](O* o) { o->set_hs_max_width_m(1.5); });
    relax("trunk narrower than HSmin", [](O* o) { o->set_hs_min_width_m(0.02); });
    relax("trunk top too low", [](O* o) { o->set_trunk_min_top_m(0); });
    relax("match radius", [](O* o) { o->set_leg_match_radius_m(0.6); });
    relax("Dmax 0.25", [](O* o) { o->set_cluster_max_gap_m(0.25); });
    relax("Dmax 0.08", [](O* o) { o->set_cluster_max_gap_m(0.08); });
    return d;
  }

  void Add(const sim::OfficeScene& scene, const sim::SimLidarScan& scan,
           const objects::LevelCloud& cloud, const objects::DetectionContext& context,
           const std::vector<Truth>& people, const std::vector<Eigen::Vector2d>& found,
           bool sampled) {
    scan_objects_ = scene.world.objects().size();
    if (sampled) {
      for (const Truth& t : people) {
        if (t.eligible && NearestDistance(found, t.centre_W) > kMatchM)
          ++miss_[MissCause(scan, cloud, context, t, found)];
      }
    }
    TallyFalse(
        people, found, [&](const Eigen::Vector2d& p) { return FalseCause(scene, scan, p); },
        &false_);
  }

  void Print() const {
    PrintTally("people missed (object-scans)", miss_);
    PrintTally("false people (detections)", false_);
  }

 private:
  std::string MissCause(const sim::SimLidarScan& scan, const objects::LevelCloud& cloud,
                        const objects::DetectionContext& context, const Truth& t,
                        const std::vector<Eigen::Vector2d>& found) const {
    if (NearestDistance(found, t.centre_W) <= 2 * kMatchM) return "position (30-60 cm)";
    const double ls_low = base_.s1_m(), ls_high = ls_low + base_.ls_height_m();
    const double hs_low = ls_high + base_.s2_m(), hs_high = hs_low + base_.hs_height_m();
    const size_t objects = scan_objects_;
    const VisiblePart legs =
        VisibleParts(scan, objects, ls_low, ls_high, cloud.sensor_height_m)[t.id];
    const VisiblePart trunk =
        VisibleParts(scan, objects, hs_low, hs_high, cloud.sensor_height_m)[t.id];
    if (legs.steps < 2) return "legs hidden";
    if (trunk.steps < 3) return "trunk hidden";
    const auto finds = [&](const objects::HeightSegmentation& d,
                           const objects::DetectionContext& c) {
      for (const objects::Detection& x : d.Detect(cloud, c)) {
        const Eigen::Vector2d p_W =
            (c.T_W_S * Eigen::Vector3d(x.position_S.x(), x.position_S.y(), 0)).head<2>();
        if ((p_W - t.centre_W).norm() <= kMatchM) return true;
      }
      return false;
    };
    if (finds(relaxed_.front().second, {context.T_W_S, nullptr})) return relaxed_.front().first;
    for (size_t k = 1; k < relaxed_.size(); ++k) {
      if (finds(relaxed_[k].second, context)) return relaxed_[k].first;
    }
    return "unknown (several)";
  }

  static std::string FalseCause(const sim::OfficeScene& scene, const sim::SimLidarScan& scan,
                                const Eigen::Vector2d& p_W) {
    double best = 2 * kMatchM;
    std::string cause = "elsewhere";
    const double range = (p_W - scan.T_W_S.translation().head<2>()).norm();
    const char* band = range < 2.7 ? " (< 2.7 m)" : range < 5.4 ? " (2.7-5.4 m)" : " (> 5.4 m)";
    for (size_t i = 0; i < scene.world.objects().size(); ++i) {
      const sim::WorldObject& o = scene.world.objects()[i];
      const sim::OfficeObjectInfo& info = scene.info[i];
      if (info.person_state == sim::PersonState::kSitting &&
          (o.centre_W.head<2>() - p_W).norm() < 2 * kMatchM) {
        return "sitting person 30-60 cm off";
      }
    }
    for (size_t i = 0; i < scene.world.objects().size(); ++i) {
      const sim::WorldObject& o = scene.world.objects()[i];
      const sim::OfficeObjectInfo& info = scene.info[i];
      const Eigen::Vector2d c = GroundCentre(scene, i);
      const double d = (c - p_W).norm();
      if (d >= best) continue;
      best = d;
      switch (o.class_id) {
        case sim::kOfficeChairStarBase:
          cause = std::string("chair type 1") + band;
          break;
        case sim::kOfficeChairFourLegs:
          cause = std::string("chair type 2") + band;
          break;
        case sim::kOfficePerson:
          cause = info.person_state == sim::PersonState::kSitting ? "sitting person"
                                                                  : "person 30-60 cm off";
          break;
        case sim::kOfficeDoor:
          cause = "door";
          break;
        case sim::kOfficeTable:
          cause = "table";
          break;
        default:
          cause = "other object";
      }
    }
    return cause;
  }

  proto::HeightSegmentationOptions base_;
  size_t scan_objects_ = 0;
  std::vector<std::pair<std::string, objects::HeightSegmentation>> relaxed_;
  CauseTally miss_, false_;
};

// What a wrong detection at `p_W` is, for the false chairs and doors of the diagnosis: the
// nearest true object within 60 cm (people by state, chairs by type), else the class of the
// scan's nearest return within 30 cm (a wall, a desk, the floor), else "elsewhere".
inline std::string FalseObjectCause(const sim::OfficeScene& scene, const sim::SimLidarScan& scan,
                                    const Eigen::Vector2d& p_W) {
  double best = 2 * kMatchM;
  std::string cause;
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    const sim::WorldObject& o = scene.world.objects()[i];
    const sim::OfficeObjectInfo& info = scene.info[i];
    const Eigen::Vector2d c = GroundCentre(scene, i);
    const double d = (c - p_W).norm();
    if (d >= best) continue;
    best = d;
    cause = scene.world.ClassName(o.class_id);
    if (o.class_id == sim::kOfficePerson) {
      cause += info.person_state == sim::PersonState::kSitting   ? " sitting"
               : info.person_state == sim::PersonState::kWalking ? " walking"
                                                                 : " standing";
    }
    if (o.class_id == sim::kOfficeDoor) cause += info.door_open ? " (open)" : " (shut)";
  }
  if (!cause.empty()) return "near " + cause;
  best = kMatchM;
  for (size_t i = 0; i < scan.scan.points.size(); ++i) {
    if (scan.scan.points[i].range_m <= 0) continue;
    const double d = ((scan.T_W_S * scan.scan.points[i].p_S.cast<double>()).head<2>() - p_W).norm();
    if (d >= best) continue;
    best = d;
    cause = "on " + scene.world.ClassName(scan.class_id[i]);
  }
  return cause.empty() ? "elsewhere" : cause;
}

// Whether one of `found` (sensor frame) lies within 30 cm of `centre_W`.
inline bool FindsAt(const std::vector<objects::Detection>& found, const Eigen::Isometry3d& T_W_S,
                    const Eigen::Vector2d& centre_W) {
  for (const objects::Detection& x : found) {
    const Eigen::Vector2d p_W =
        (T_W_S * Eigen::Vector3d(x.position_S.x(), x.position_S.y(), 0)).head<2>();
    if ((p_W - centre_W).norm() <= kMatchM) return true;
  }
  return false;
}

// The diagnosis of the depth segmentation (PAINTBRUSH_OBJECTS_DIAGNOSE set): each open doorway in
// view that is missed, named by one cause, first match wins: a detection 30–60 cm off
// (position); else the first check of the detector that, switched off or widened alone, finds it;
// else "several" when all of them together do, and "no gap found" when even that does not. False
// doors by FalseObjectCause.
class DoorDiagnosis {
 public:
  static std::optional<DoorDiagnosis> Create(const proto::DepthSegmentationOptions& base) {
    if (std::getenv("PAINTBRUSH_OBJECTS_DIAGNOSE") == nullptr) return std::nullopt;
    DoorDiagnosis d;
    using O = proto::DepthSegmentationOptions;
    const auto relaxed = [&](auto change) {
      O o = base;
      change(&o);
      return *objects::DepthSegmentation::Create(o);
    };
    const auto relax = [&](const char* name, auto change) {
      d.relaxed_.emplace_back(name, relaxed(change));
    };
    relax("line of sight (seen edge on)", [](O* o) { o->set_min_view_angle_deg(0); });
    relax("jamb height", [](O* o) { o->set_jamb_min_height_m(0); });
    relax("wall cluster too short", [](O* o) { o->set_jamb_min_length_m(0); });
    relax("leaf / depth behind", [](O* o) { o->set_min_depth_behind_m(0); });
    relax("gap too narrow", [](O* o) { o->set_min_width_m(0.6); });
    relax("gap too wide", [](O* o) { o->set_max_width_m(1.3); });
    relax("range", [](O* o) { o->set_max_range_m(15); });
    relax("Dmax 0.3", [](O* o) { o->set_cluster_max_gap_m(0.3); });
    relax("Dmax 0.8", [](O* o) { o->set_cluster_max_gap_m(0.8); });
    d.all_relaxed_.push_back(relaxed([](O* o) {
      o->set_min_view_angle_deg(0), o->set_jamb_min_height_m(0), o->set_jamb_min_length_m(0);
      o->set_min_depth_behind_m(0), o->set_min_width_m(0.6), o->set_max_width_m(1.3);
      o->set_max_range_m(15);
    }));
    return d;
  }

  void Add(const sim::OfficeScene& scene, const sim::SimLidarScan& scan,
           const objects::LevelCloud& cloud, const std::vector<Truth>& doors,
           const std::vector<Eigen::Vector2d>& found, bool sampled) {
    if (sampled) {
      for (const Truth& t : doors) {
        if (t.eligible && NearestDistance(found, t.centre_W) > kMatchM)
          ++miss_[MissCause(scan, cloud, t, found)];
      }
    }
    TallyFalse(
        doors, found, [&](const Eigen::Vector2d& p) { return FalseObjectCause(scene, scan, p); },
        &false_);
  }

  void Print() const {
    PrintTally("doors missed (object-scans)", miss_);
    PrintTally("false doors (detections)", false_);
  }

 private:
  std::string MissCause(const sim::SimLidarScan& scan, const objects::LevelCloud& cloud,
                        const Truth& t, const std::vector<Eigen::Vector2d>& found) const {
    if (NearestDistance(found, t.centre_W) <= 2 * kMatchM) return "position (30-60 cm)";
    for (const auto& [name, detector] : relaxed_) {
      if (FindsAt(detector.Detect(cloud), scan.T_W_S, t.centre_W)) return name;
    }
    if (FindsAt(all_relaxed_.front().Detect(cloud), scan.T_W_S, t.centre_W)) return "several";
    return "no gap found";
  }

  std::vector<std::pair<std::string, objects::DepthSegmentation>> relaxed_;
  std::vector<objects::DepthSegmentation> all_relaxed_;
  CauseTally miss_, false_;
};

// The false chairs of the diagnosis (PAINTBRUSH_OBJECTS_DIAGNOSE set), by FalseObjectCause.
class ChairDiagnosis {
 public:
  static std::optional<ChairDiagnosis> Create() {
    if (std::getenv("PAINTBRUSH_OBJECTS_DIAGNOSE") == nullptr) return std::nullopt;
    return ChairDiagnosis();
  }

  void Add(const sim::OfficeScene& scene, const sim::SimLidarScan& scan,
           const std::vector<Truth>& chairs, const std::vector<Eigen::Vector2d>& found) {
    TallyFalse(
        chairs, found, [&](const Eigen::Vector2d& p) { return FalseObjectCause(scene, scan, p); },
        &false_);
  }

  void Print() const { PrintTally("false chairs (detections)", false_); }

 private:
  CauseTally false_;
};

// Diagnosis (PAINTBRUSH_OBJECTS_DIAGNOSE set): a false static object of the final layer on
// stderr, with the nearest true objects of the office (class, distance).
inline void DiagnoseFalseLayerObject(const server::LayerObject& o, const sim::OfficeScene& scene) {
  std::vector<std::pair<double, int>> near;
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    near.push_back({(GroundCentre(scene, i) - o.position_W).norm(), static_cast<int>(i)});
  }
  std::sort(near.begin(), near.end());
  std::fprintf(stderr,
               "layer false %s at (%.2f, %.2f) hits %d confidence %.2f near:", o.label.c_str(),
               o.position_W.x(), o.position_W.y(), o.hits, o.confidence);
  for (size_t k = 0; k < std::min<size_t>(3, near.size()); ++k) {
    const sim::WorldObject& t = scene.world.objects()[near[k].second];
    std::fprintf(stderr, " %s %.2f m (room %d)", scene.world.ClassName(t.class_id).c_str(),
                 near[k].first, scene.info[near[k].second].room);
  }
  std::fprintf(stderr, "\n");
}

}  // namespace paintbrush::bench::objects_eval
