// Eval suite "objects": the structural object detectors (common/objects/, deploy/objects.pbtxt)
// on the simulated office, following the LiDAR paper's protocol. The robot drives the office's
// loop (OfficeRobotPath) with the simulated VLP-16 0.4 m up at 0.1° steps and 5 Hz (the
// resolution of Table 2's Hr), 3 cm range noise, deskewed; walking people move with the scan
// times. Every scan goes through all three detectors (people, as the paper does, and chairs
// filtered by the office's traversable map) and into the object layer (server/objects/).
//   tpr_people / tpr_chairs / tpr_doors: of the objects the scan can show (below), those with a
//     detection of their class within 30 cm; over the first 1000 scans that show one of the class.
//     People: standing or walking, within 12 m, ≥ 3 returns in each of the two height sections,
//     and ≥ 15 cm (HSmin) of them across shown by the higher section's nearest returns.
//     Chairs: unoccupied, centre at D ± 0.3 m, ≥ 2 returns on each of the θl and θm rings.
//     Doors: open (a shut leaf continues the wall: the depth segmentation finds openings), the
//     opening centre within 5 m, seen at ≤ 65° from the wall's normal from outside the wall (not
//     from within the doorway), its centre and both jambs in line of sight (the door's own leaf
//     blocks it too) and in directions the scan sampled (tpr_open_doors, kept from when shut
//     doors counted, is now the same).
//   err_cm_*: mean distance of those detections from the true centre (the bounding box's centre;
//     a door's opening centre), chairs by type.
//   precision_*: of all detections of the class in every scan, those within 30 cm of a true object
//     of the class (any person, chair or door of the office).
//   doors_found / chairs_found: of the doors / chairs some scan could show (doors_seen,
//     chairs_seen), those with an object of the final layer within 30 cm; false_positives: final
//     static objects with no true object of their class within 30 cm. The layer gets every scan's
//     cloud, so objects whose place later shows empty lose confidence.
// PAINTBRUSH_OBJECTS_DIAGNOSE set: the missed and false people and doors and the false chairs by
// cause on stderr, and each false static object of the final layer (objects_diagnosis.h).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "common/objects/detector_options.h"
#include "common/objects/object_detectors.h"
#include "common/options.h"
#include "server/objects/object_layer.h"
#include "tests/eval/eval_suites.h"
#include "tests/eval/objects_diagnosis.h"
#include "tests/eval/objects_eval_truth.h"

namespace paintbrush::bench {
namespace {

namespace sim = client::sim;
using objects_eval::ChairDiagnosis;
using objects_eval::DiagnoseFalseLayerObject;
using objects_eval::DoorDiagnosis;
using objects_eval::kMatchM;
using objects_eval::NearestDistance;
using objects_eval::PeopleDiagnosis;
using objects_eval::Truth;
using objects_eval::VisiblePart;
using objects_eval::VisibleParts;
constexpr uint32_t kDefaultSeed = 1;
constexpr int kSamplesPerClass = 1000;
constexpr uint64_t kMaxScans = 3000;
// A person is in view when the higher section (Table 2's heights) shows at least HSmin of them
// across, as the nearest returns of their steps: a sliver past a door jamb or a partition's
// end is not a person in view.
constexpr double kTrunkLowM = 0.85, kTrunkHighM = 1.5, kMinTrunkShownM = 0.15;
// A doorway is in view from at least this far off its wall's faces (the sensor's own clearance
// from the wall it is about to pass through).
constexpr double kSensorClearM = 0.05;
enum Kind { kPeople = 0, kChairs = 1, kDoors = 2, kKinds = 3 };
constexpr const char* kLabels[kKinds] = {"person", "chair", "door"};

struct ClassTally {
  int scans = 0, eligible = 0, found = 0, open_eligible = 0, open_found = 0;
  int detections = 0, correct = 0;
  std::vector<double> error_cm, error_cm_type1, error_cm_type2;
};

struct Tally {
  ClassTally kind[kKinds];
  std::set<uint16_t> chairs_seen, doors_seen;
  uint64_t scans = 0;
};

// Returns of each object in the two height sections and on the θl / θm rings.
struct ObjectReturns {
  int lower = 0, higher = 0, leg_ring = 0, back_ring = 0;
};

std::vector<ObjectReturns> CountReturns(const sim::SimLidarScan& scan, size_t objects) {
  std::vector<ObjectReturns> count(objects + 1);
  for (size_t i = 0; i < scan.scan.points.size(); ++i) {
    const LidarPoint& p = scan.scan.points[i];
    const uint16_t id = scan.object_id[i];
    if (p.range_m <= 0 || id == 0 || id > objects) continue;
    const double h = (scan.T_W_S * p.p_S.cast<double>()).z();
    count[id].lower += h > 0.25 && h < 0.75;
    count[id].higher += h > 0.85 && h < 1.5;
    count[id].leg_ring += p.ring == 5;    // −5°
    count[id].back_ring += p.ring == 12;  // 9°
  }
  return count;
}

// Whether a ray at sensor height reaches `target_W` (to within 2 %) unblocked.
bool InSight(const sim::World& world, const Eigen::Vector3d& sensor_W,
             const Eigen::Vector2d& target_W) {
  const Eigen::Vector3d d = Eigen::Vector3d(target_W.x(), target_W.y(), sensor_W.z()) - sensor_W;
  const double distance = d.norm();
  const sim::RayHit hit = world.Cast(sensor_W, d / distance, 1e-6, 0.98 * distance);
  return !hit.hit();
}

// Per 0.1° step of the scan's azimuth (in its sensor frame), whether the scan has a return
// there: a scan taken while the robot turns on the spot, deskewed, leaves a wedge unscanned.
std::vector<char> ScannedSteps(const sim::SimLidarScan& scan) {
  std::vector<char> scanned(3600, 0);
  for (const LidarPoint& p : scan.scan.points) {
    if (p.range_m <= 0) continue;
    double az = std::atan2(p.p_S.y(), p.p_S.x()) * 180 / M_PI;
    if (az < 0) az += 360;
    scanned[std::min(3599, static_cast<int>(az / 0.1))] = 1;
  }
  return scanned;
}

// Whether the scan sampled the direction of `target_W` (a return within 0.3° of it).
bool Scanned(const std::vector<char>& scanned, const Eigen::Isometry3d& T_W_S,
             const Eigen::Vector2d& target_W) {
  const Eigen::Vector3d t_S = T_W_S.inverse() * Eigen::Vector3d(target_W.x(), target_W.y(), 0);
  double az = std::atan2(t_S.y(), t_S.x()) * 180 / M_PI;
  if (az < 0) az += 360;
  const int step = std::min(3599, static_cast<int>(az / 0.1));
  for (int k = -3; k <= 3; ++k) {
    if (scanned[(step + k + 3600) % 3600]) return true;
  }
  return false;
}

// Whether the scan shows the door as the depth segmentation sees one: an opening (the leaf swung
// open; a closed leaf continues the wall) whose centre lies within 5 m, seen at ≤ 65° from the
// wall's normal from outside the wall (from within its thickness, in the doorway, the jambs lie
// either side of the sensor: no gap ahead), with its centre and both jambs (just inside the
// opening) in line of sight, the door's own leaf included (seen from the room it swings into it
// hides the hinge jamb), and all three directions sampled by the scan.
bool DoorVisible(const sim::World& world, const sim::SimLidarScan& scan,
                 const std::vector<char>& scanned, const sim::OfficeObjectInfo& door) {
  if (!door.door_open) return false;
  const Eigen::Vector3d sensor_W = scan.T_W_S.translation();
  const Eigen::Vector2d& centre_W = door.door_opening_centre_W;
  const Eigen::Vector2d d = centre_W - sensor_W.head<2>();
  const double distance = d.norm();
  const Eigen::Vector2d along(std::cos(door.door_wall_yaw), std::sin(door.door_wall_yaw));
  const double off_wall = std::abs(d.x() * along.y() - d.y() * along.x());
  if (distance > 5.0 || off_wall < std::cos(65.0 * M_PI / 180) * distance) return false;
  if (off_wall <= 0.5 * sim::OfficeLayout::kWallThicknessM + kSensorClearM) return false;
  const double inside = 0.5 * door.door_width_m - 0.05;
  for (const Eigen::Vector2d& p : {centre_W, Eigen::Vector2d(centre_W - inside * along),
                                   Eigen::Vector2d(centre_W + inside * along)}) {
    if (!InSight(world, sensor_W, p)) return false;
    if (!Scanned(scanned, scan.T_W_S, p)) return false;
  }
  return true;
}

// The true objects of each kind in one scan, with which of them the scan can show.
void TruthOf(const sim::OfficeScene& scene, const sim::SimLidarScan& scan, double reference_m,
             std::vector<Truth>* by_kind) {
  const std::vector<sim::WorldObject>& objects = scene.world.objects();
  const std::vector<ObjectReturns> returns = CountReturns(scan, objects.size());
  const std::vector<VisiblePart> trunks =
      VisibleParts(scan, objects.size(), kTrunkLowM, kTrunkHighM, scan.T_W_S.translation().z());
  const Eigen::Vector3d sensor_W = scan.T_W_S.translation();
  const std::vector<char> scanned = ScannedSteps(scan);
  std::set<uint16_t> occupied;
  for (const sim::OfficeObjectInfo& info : scene.info) {
    if (info.person_state == sim::PersonState::kSitting) occupied.insert(info.seat_object_id);
  }
  for (size_t i = 0; i < objects.size(); ++i) {
    const sim::WorldObject& o = objects[i];
    const sim::OfficeObjectInfo& info = scene.info[i];
    const ObjectReturns& r = returns[o.id];
    Truth t{o.centre_W.head<2>(), o.id, o.class_id, false, info.door_open};
    const double range = (t.centre_W - sensor_W.head<2>()).norm();
    if (o.class_id == sim::kOfficePerson) {
      t.eligible = info.person_state != sim::PersonState::kSitting && range <= 12 && r.lower >= 3 &&
                   r.higher >= 3 && trunks[o.id].width_m >= kMinTrunkShownM;
      by_kind[kPeople].push_back(t);
    } else if (o.class_id == sim::kOfficeChairStarBase || o.class_id == sim::kOfficeChairFourLegs) {
      t.eligible = !occupied.count(o.id) && std::abs(range - reference_m) <= 0.3 &&
                   r.leg_ring >= 2 && r.back_ring >= 2;
      by_kind[kChairs].push_back(t);
    } else if (o.class_id == sim::kOfficeDoor) {
      t.centre_W = info.door_opening_centre_W;
      t.eligible = DoorVisible(scene.world, scan, scanned, info);
      by_kind[kDoors].push_back(t);
    }
  }
}

// The office's traversable map (5 cm cells): the floor less walls, fixed furniture (desks,
// tables) and door leaves below 1.5 m, grown by 10 cm, as a map built from the robot's scans
// would hold them (doors do not move in the office). Lintels over the doors stay out, so open
// doorways are free.
objects::TraversableMap OfficeTraversable(const sim::OfficeScene& scene) {
  objects::TraversableMap map;
  map.resolution_m = 0.05;
  map.width = static_cast<int>(sim::OfficeLayout::kLengthM / map.resolution_m);
  map.height = static_cast<int>(sim::OfficeLayout::kWidthM / map.resolution_m);
  map.traversable.assign(static_cast<size_t>(map.width) * map.height, 1);
  constexpr double kGrowM = 0.1;
  for (const sim::Primitive& p : scene.world.primitives()) {
    if (p.class_id != sim::kOfficeWall && p.class_id != sim::kOfficeTable &&
        p.class_id != sim::kOfficeDoor) {
      continue;
    }
    Eigen::Vector3d half = p.half_extents;
    if (p.shape == sim::Shape::kCylinder) half.y() = half.x();
    if (p.centre_W.z() - std::abs((p.R_W_P * half).z()) > 1.5) continue;
    const double reach = half.head<2>().norm() + kGrowM;
    for (double y = p.centre_W.y() - reach; y <= p.centre_W.y() + reach; y += map.resolution_m) {
      for (double x = p.centre_W.x() - reach; x <= p.centre_W.x() + reach; x += map.resolution_m) {
        const Eigen::Vector3d local =
            p.R_W_P.transpose() * (Eigen::Vector3d(x, y, p.centre_W.z()) - p.centre_W);
        if (std::abs(local.x()) > half.x() + kGrowM || std::abs(local.y()) > half.y() + kGrowM)
          continue;
        const int cx = static_cast<int>(std::floor(x / map.resolution_m));
        const int cy = static_cast<int>(std::floor(y / map.resolution_m));
        if (cx >= 0 && cy >= 0 && cx < map.width && cy < map.height)
          map.traversable[static_cast<size_t>(cy) * map.width + cx] = 0;
      }
    }
  }
  return map;
}

// One scan's detections of one kind against its truth.
void ScoreKind(Kind kind, const std::vector<Truth>& truth,
               const std::vector<Eigen::Vector2d>& found, Tally* tally) {
  ClassTally& t = tally->kind[kind];
  std::vector<Eigen::Vector2d> all;
  for (const Truth& o : truth) all.push_back(o.centre_W);
  t.detections += static_cast<int>(found.size());
  for (const Eigen::Vector2d& p : found) t.correct += NearestDistance(all, p) <= kMatchM;
  const bool shows =
      std::any_of(truth.begin(), truth.end(), [](const Truth& o) { return o.eligible; });
  if (!shows || t.scans >= kSamplesPerClass) return;
  ++t.scans;
  for (const Truth& o : truth) {
    if (!o.eligible) continue;
    if (kind == kChairs) tally->chairs_seen.insert(o.id);
    if (kind == kDoors) tally->doors_seen.insert(o.id);
    const double error = NearestDistance(found, o.centre_W);
    const bool hit = error <= kMatchM;
    ++t.eligible;
    t.found += hit;
    t.open_eligible += o.open;
    t.open_found += o.open && hit;
    if (!hit) continue;
    t.error_cm.push_back(100 * error);
    if (kind == kChairs) {
      (o.class_id == sim::kOfficeChairStarBase ? t.error_cm_type1 : t.error_cm_type2)
          .push_back(100 * error);
    }
  }
}

// Detections of each kind in the map frame (chairs flagged taller than a chair are left out).
void DetectionsByKind(const std::vector<objects::Detection>& detections,
                      const Eigen::Isometry3d& T_W_S, std::vector<Eigen::Vector2d>* by_kind) {
  for (const objects::Detection& d : detections) {
    for (int k = 0; k < kKinds; ++k) {
      if (d.label != kLabels[k]) continue;
      if (d.top_layer_hit) continue;
      by_kind[k].push_back(
          (T_W_S * Eigen::Vector3d(d.position_S.x(), d.position_S.y(), 0)).head<2>());
    }
  }
}

double Mean(const std::vector<double>& v) {
  return v.empty() ? std::nan("") : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}
double Ratio(int a, int b) { return b > 0 ? static_cast<double>(a) / b : std::nan(""); }

bool Done(const Tally& t) {
  for (const ClassTally& k : t.kind) {
    if (k.scans < kSamplesPerClass) return false;
  }
  return true;
}

// The final layer against the office's truth (at time 0: doors and chairs do not move).
void ScoreLayer(const server::ObjectLayer& layer, const sim::OfficeScene& scene, const Tally& tally,
                Metrics* metrics) {
  std::vector<Eigen::Vector2d> layer_doors, layer_chairs;
  int false_positives = 0;
  std::vector<Eigen::Vector2d> true_doors, true_chairs;
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    const sim::WorldObject& o = scene.world.objects()[i];
    if (o.class_id == sim::kOfficeDoor) true_doors.push_back(scene.info[i].door_opening_centre_W);
    if (o.class_id == sim::kOfficeChairStarBase || o.class_id == sim::kOfficeChairFourLegs)
      true_chairs.push_back(o.centre_W.head<2>());
  }
  const bool diagnose = std::getenv("PAINTBRUSH_OBJECTS_DIAGNOSE") != nullptr;
  for (const server::LayerObject& o : layer.Objects()) {
    if (o.moving) continue;
    const bool door = o.label == "door";
    (door ? layer_doors : layer_chairs).push_back(o.position_W);
    const bool is_false = NearestDistance(door ? true_doors : true_chairs, o.position_W) > kMatchM;
    false_positives += is_false;
    if (diagnose && is_false) DiagnoseFalseLayerObject(o, scene);
  }
  // Found: of the doors and chairs some scan could show (a door shut all the walk is wall).
  int doors_found = 0, chairs_found = 0;
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    const sim::WorldObject& o = scene.world.objects()[i];
    if (tally.doors_seen.count(o.id)) {
      doors_found += NearestDistance(layer_doors, scene.info[i].door_opening_centre_W) <= kMatchM;
    }
    if (tally.chairs_seen.count(o.id)) {
      chairs_found += NearestDistance(layer_chairs, o.centre_W.head<2>()) <= kMatchM;
    }
  }
  metrics->push_back({"doors_found", doors_found});
  metrics->push_back({"doors_seen", static_cast<double>(tally.doors_seen.size())});
  metrics->push_back({"doors_total", static_cast<double>(true_doors.size())});
  metrics->push_back({"chairs_found", chairs_found});
  metrics->push_back({"chairs_seen", static_cast<double>(tally.chairs_seen.size())});
  metrics->push_back({"chairs_total", static_cast<double>(true_chairs.size())});
  metrics->push_back({"false_positives", false_positives});
}

Metrics TallyMetrics(const Tally& t) {
  const ClassTally& p = t.kind[kPeople];
  const ClassTally& c = t.kind[kChairs];
  const ClassTally& d = t.kind[kDoors];
  return {{"tpr_people", Ratio(p.found, p.eligible)},
          {"tpr_chairs", Ratio(c.found, c.eligible)},
          {"tpr_doors", Ratio(d.found, d.eligible)},
          {"tpr_open_doors", Ratio(d.open_found, d.open_eligible)},
          {"err_cm_people", Mean(p.error_cm)},
          {"err_cm_chair_type1", Mean(c.error_cm_type1)},
          {"err_cm_chair_type2", Mean(c.error_cm_type2)},
          {"err_cm_doors", Mean(d.error_cm)},
          {"precision_people", Ratio(p.correct, p.detections)},
          {"precision_chairs", Ratio(c.correct, c.detections)},
          {"precision_doors", Ratio(d.correct, d.detections)},
          {"scans_people", p.scans},
          {"scans_chairs", c.scans},
          {"scans_doors", d.scans},
          {"scans", static_cast<double>(t.scans)}};
}

Result<Metrics> RunObjectsEval(const SuiteOptions& options) {
  const uint32_t seed = options.seed > 0 ? static_cast<uint32_t>(options.seed) : kDefaultSeed;
  Result<proto::ObjectsOptions> detector_options =
      objects::LoadObjectsOptions(ProjectRoot() + "/deploy/objects.pbtxt");
  if (!detector_options.ok()) return detector_options.status();
  Result<objects::ObjectDetectors> detectors = objects::ObjectDetectors::Create(*detector_options);
  if (!detectors.ok()) return detectors.status();
  sim::LidarSimOptions lidar_options;
  lidar_options.azimuth_step_deg = 0.1;
  lidar_options.rate_hz = 5;
  lidar_options.motion = sim::LidarMotion::kDeskewed;
  Result<sim::LidarSimulator> lidar = sim::LidarSimulator::Create(lidar_options);
  if (!lidar.ok()) return lidar.status();
  Result<sim::RobotTrajectory> robot = sim::RobotTrajectory::Create(sim::OfficeRobotPath(seed));
  if (!robot.ok()) return robot.status();
  server::ObjectLayer layer(detector_options->layer());
  const objects::TraversableMap traversable = OfficeTraversable(sim::BuildOfficeScene(seed, 0));
  const double reference_m = detector_options->angle(0).reference_distance_m();
  const float mount = static_cast<float>(lidar_options.mount_height_m);
  Tally tally;
  std::optional<PeopleDiagnosis> diagnosis =
      PeopleDiagnosis::Create(detectors->options().height(0));
  std::optional<DoorDiagnosis> door_diagnosis =
      DoorDiagnosis::Create(detectors->options().depth(0));
  std::optional<ChairDiagnosis> chair_diagnosis = ChairDiagnosis::Create();
  for (uint64_t i = 0; i < kMaxScans && !Done(tally); ++i, ++tally.scans) {
    const sim::OfficeScene scene = sim::BuildOfficeScene(seed, lidar->ScanStartS(i));
    const sim::SimLidarScan scan = lidar->Scan(scene.world, *robot, i, seed);
    const objects::LevelCloud cloud = objects::MakeLevelCloud(scan.scan, mount);
    const std::vector<objects::Detection> found =
        detectors->Detect(cloud, {scan.T_W_S, &traversable});
    layer.AddScan(found, scan.T_W_S, scan.scan.stamp_ns, cloud);
    std::vector<Truth> truth[kKinds];
    TruthOf(scene, scan, reference_m, truth);
    std::vector<Eigen::Vector2d> by_kind[kKinds];
    DetectionsByKind(found, scan.T_W_S, by_kind);
    if (diagnosis) {
      diagnosis->Add(scene, scan, cloud, {scan.T_W_S, &traversable}, truth[kPeople],
                     by_kind[kPeople], tally.kind[kPeople].scans < kSamplesPerClass);
      door_diagnosis->Add(scene, scan, cloud, truth[kDoors], by_kind[kDoors],
                          tally.kind[kDoors].scans < kSamplesPerClass);
      chair_diagnosis->Add(scene, scan, truth[kChairs], by_kind[kChairs]);
    }
    for (int k = 0; k < kKinds; ++k) ScoreKind(static_cast<Kind>(k), truth[k], by_kind[k], &tally);
    if (i % 200 == 0) {
      Progress("objects: scan %llu, samples people %d chairs %d doors %d\n",
               static_cast<unsigned long long>(i), tally.kind[kPeople].scans,
               tally.kind[kChairs].scans, tally.kind[kDoors].scans);
    }
  }
  if (diagnosis) {
    diagnosis->Print();
    door_diagnosis->Print();
    chair_diagnosis->Print();
  }
  Metrics metrics = TallyMetrics(tally);
  ScoreLayer(layer, sim::BuildOfficeScene(seed, 0), tally, &metrics);
  return metrics;
}

}  // namespace

Suite ObjectsEvalSuite() {
  return {"objects",
          "people, chair and door detection (height, angle, depth segmentation) on the "
          "simulated office: TPR, errors, precision, final layer",
          {"seed"},
          RunObjectsEval};
}

}  // namespace paintbrush::bench
