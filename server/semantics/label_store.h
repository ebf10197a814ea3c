// Semantic labels of surface voxels in plain C++: the class table (user classes created on the fly
// by name, renamed, merged when misnamed, coloured), strokes and the stroke-to-voxels selection,
// the label command, and the modes of the semantic pipeline. Voxel keys, class ids, provenance and
// the rule of which label wins are the map's label layer's plain types (server/map/voxel_label.h),
// used here under the same names; nothing here knows OpenVDB.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <Eigen/Core>

#include "common/status.h"
#include "server/map/voxel_label.h"

namespace paintbrush::semantics {

using map::ClassId;
using map::IncomingLabelWins;
using map::kNoClass;
using map::Provenance;
using map::VoxelKey;
using map::VoxelKeyHash;
using map::VoxelLabel;

using SurfaceVoxelSet = std::unordered_set<VoxelKey, VoxelKeyHash>;

// The voxel holding p_W: floor(p_W / voxel_size) per axis.
VoxelKey VoxelKeyAt(const Eigen::Vector3f& p_W, float voxel_size_m);
// The centre of a voxel, in the world frame.
Eigen::Vector3f VoxelCentre(const VoxelKey& key, float voxel_size_m);

struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  friend bool operator==(const Rgb8&, const Rgb8&) = default;
};

struct SemanticClass {
  ClassId id = kNoClass;
  std::string name;
  Rgb8 colour;
};

// A distinct colour per class id (golden-angle hues), the default until a user sets one.
Rgb8 DefaultClassColour(ClassId id);

// The classes users have named. NOT thread safe (the service owns one and serialises commands).
class ClassTable {
 public:
  // The most classes the mean-field CRF takes (it needs one more for "no class").
  static constexpr int kMaxClassesLimit = 1023;

  // At most `max_classes` classes are ever created (ids are never reused), at most
  // kMaxClassesLimit.
  explicit ClassTable(int max_classes = kMaxClassesLimit) : max_classes_(max_classes) {}

  // The class called `name`, created (with its default colour) if there is none. Names are
  // compared exactly; a name CheckClassName() refuses (server/semantics/class_name.h: printable,
  // NFC, at most 64 bytes) or the table being full (INVALID_ARGUMENT naming
  // semantics.max_classes) is an error.
  Result<ClassId> FindOrCreate(std::string_view name);
  // The class called `name`, or NOT_FOUND.
  Result<ClassId> Find(std::string_view name) const;
  // The class with this id, or nullptr (never created, or merged away).
  const SemanticClass* Get(ClassId id) const;
  // Renames a class; an error if the id is unknown or another class has the name.
  Status Rename(ClassId id, std::string_view new_name);
  Status SetColour(ClassId id, Rgb8 colour);
  // Correction of a misnamed class ("three" heard for "tree"): `from` disappears and its voxels
  // and examples belong to `into` (callers relabel them: VoxelLabels::ReplaceClass and
  // ExampleStore::ReplaceClass).
  Status Merge(ClassId from, ClassId into);
  // The live classes in id order.
  std::vector<SemanticClass> Classes() const;
  // One past the highest id ever created: the length of a posterior indexed by class id.
  int id_bound() const { return static_cast<int>(classes_.size()) + 1; }
  // Classes ever created (merged ones included: their ids stay taken), and the limit.
  int created() const { return static_cast<int>(classes_.size()); }
  int max_classes() const { return max_classes_; }

 private:
  static Status ValidName(std::string_view name);
  int max_classes_;
  // Index = id - 1; nullopt where a class was merged away.
  std::vector<std::optional<SemanticClass>> classes_;
};

// "none", "user", "propagated" or "predicted".
const char* ProvenanceName(Provenance provenance);

// Labels of surface voxels by key. NOT thread safe.
class VoxelLabels {
 public:
  // Applies `label` unless IncomingLabelWins says no; true if it was applied.
  bool Set(const VoxelKey& key, VoxelLabel label);
  // kNone/kNoClass for a voxel never labelled.
  VoxelLabel Get(const VoxelKey& key) const;
  // Every label of class `from` becomes `into` (provenance kept); returns how many changed.
  size_t ReplaceClass(ClassId from, ClassId into);
  // Removes every label of this provenance (e.g. stale predictions after the forest changed).
  size_t ClearProvenance(Provenance provenance);
  size_t size() const { return labels_.size(); }
  const std::unordered_map<VoxelKey, VoxelLabel, VoxelKeyHash>& all() const { return labels_; }

 private:
  std::unordered_map<VoxelKey, VoxelLabel, VoxelKeyHash> labels_;
};

// A laser stroke as the server receives it: 3D points on the surface and the brush radius.
struct Stroke {
  uint64_t id = 0;
  std::vector<Eigen::Vector3f> points_W;
  float brush_radius_m = 0.05f;
};

// Strokes received from clients, by id, until a label command names them. NOT thread safe.
class StrokeBook {
 public:
  // Rejects (INVALID_ARGUMENT) a stroke without points, with a non-finite point, a radius not in
  // (0, 2 m], more than 100 000 points, or an id already present.
  Status Add(Stroke stroke);
  // The stroke with this id, or NOT_FOUND naming the id.
  Result<const Stroke*> Find(uint64_t id) const;
  Status Remove(uint64_t id);
  size_t size() const { return strokes_.size(); }

 private:
  std::unordered_map<uint64_t, Stroke> strokes_;
};

// The surface voxels whose centres lie within the brush radius (distance ≤ radius) of at least one
// stroke point, sorted and unique. Visits only the voxels in each point's radius, not the set.
std::vector<VoxelKey> StrokeToVoxels(const Stroke& stroke, const SurfaceVoxelSet& surface,
                                     float voxel_size_m);

// "Label stroke S as NAME", from a client's command.
struct LabelCommand {
  uint64_t stroke_id = 0;
  std::string class_name;
};

struct LabelCommandResult {
  ClassId class_id = kNoClass;
  bool class_created = false;
  std::vector<VoxelKey> voxels;  // the stroke's surface voxels, now user-labelled
};

// Applies a label command: the stroke's surface voxels get a user label of the named class (created
// if new). An unknown stroke id is NOT_FOUND and changes nothing (no class is created); a bad class
// name is INVALID_ARGUMENT. The stroke stays in the book (a second command may correct it).
Result<LabelCommandResult> ApplyLabelCommand(const LabelCommand& command, const StrokeBook& strokes,
                                             const SurfaceVoxelSet& surface, float voxel_size_m,
                                             ClassTable* classes, VoxelLabels* labels);

// The modes of the paper (annotate, train, test) and always-on (learning and prediction at once).
enum class SemanticMode {
  kAnnotate,  // strokes label voxels (and the CRF propagates them); no learning, no prediction
  kTrain,     // as annotate, and the forest learns in the background
  kTest,      // the forest (frozen) predicts and the CRF smooths; strokes still label
  kAlwaysOn,  // learning and prediction together; only user labels become training data
};
Result<SemanticMode> ParseSemanticMode(std::string_view name);  // "annotate", "train", ...
const char* SemanticModeName(SemanticMode mode);
inline bool LearnsIn(SemanticMode mode) {
  return mode == SemanticMode::kTrain || mode == SemanticMode::kAlwaysOn;
}
inline bool PredictsIn(SemanticMode mode) {
  return mode == SemanticMode::kTest || mode == SemanticMode::kAlwaysOn;
}
// Which labels may become training examples: user labels only, in every mode. Predicted and
// propagated labels would feed the forest its own mistakes (drift) unless a user confirms them,
// which turns them into user labels.
inline bool IsTrainingLabel(const VoxelLabel& label) {
  return label.provenance == Provenance::kUser && label.class_id != kNoClass;
}

}  // namespace paintbrush::semantics
