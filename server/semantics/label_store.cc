#include "server/semantics/label_store.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "server/semantics/class_name.h"

namespace paintbrush::semantics {

VoxelKey VoxelKeyAt(const Eigen::Vector3f& p_W, float voxel_size_m) {
  return {static_cast<int32_t>(std::floor(p_W.x() / voxel_size_m)),
          static_cast<int32_t>(std::floor(p_W.y() / voxel_size_m)),
          static_cast<int32_t>(std::floor(p_W.z() / voxel_size_m))};
}

Eigen::Vector3f VoxelCentre(const VoxelKey& key, float voxel_size_m) {
  return {(static_cast<float>(key.x) + 0.5f) * voxel_size_m,
          (static_cast<float>(key.y) + 0.5f) * voxel_size_m,
          (static_cast<float>(key.z) + 0.5f) * voxel_size_m};
}

Rgb8 DefaultClassColour(ClassId id) {
  // HSV with the golden angle between hues, full value, saturation alternating 0.85 / 0.6.
  const float hue = std::fmod(static_cast<float>(id) * 137.50776f, 360.0f) / 60.0f;
  const float s = (id % 2 == 0) ? 0.6f : 0.85f, v = 1.0f;
  const int sector = static_cast<int>(hue) % 6;
  const float f = hue - std::floor(hue);
  const float p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  float r = v, g = t, b = p;
  switch (sector) {
    case 0:
      r = v, g = t, b = p;
      break;
    case 1:
      r = q, g = v, b = p;
      break;
    case 2:
      r = p, g = v, b = t;
      break;
    case 3:
      r = p, g = q, b = v;
      break;
    case 4:
      r = t, g = p, b = v;
      break;
    default:
      r = v, g = p, b = q;
      break;
  }
  const auto byte = [](float x) { return static_cast<uint8_t>(std::lround(x * 255.0f)); };
  return {byte(r), byte(g), byte(b)};
}

Status ClassTable::ValidName(std::string_view name) { return CheckClassName(name); }

Result<ClassId> ClassTable::FindOrCreate(std::string_view name) {
  if (Result<ClassId> found = Find(name); found.ok()) return found;
  if (Status s = ValidName(name); !s.ok()) return s;
  if (created() >= std::min(max_classes_, kMaxClassesLimit)) {
    return {StatusCode::kInvalidArgument,
            "cannot create class " + QuotedForMessage(name) + ": the class table is full (" +
                std::to_string(created()) +
                " classes, limit semantics.max_classes); label with an existing class or rename "
                "one"};
  }
  const ClassId id = static_cast<ClassId>(classes_.size() + 1);
  classes_.push_back(SemanticClass{id, std::string(name), DefaultClassColour(id)});
  return id;
}

Result<ClassId> ClassTable::Find(std::string_view name) const {
  for (const auto& c : classes_) {
    if (c && c->name == name) return c->id;
  }
  return {StatusCode::kNotFound, "no class named " + QuotedForMessage(name)};
}

const SemanticClass* ClassTable::Get(ClassId id) const {
  if (id == kNoClass || id > classes_.size() || !classes_[id - 1]) return nullptr;
  return &*classes_[id - 1];
}

Status ClassTable::Rename(ClassId id, std::string_view new_name) {
  if (Get(id) == nullptr) return {StatusCode::kNotFound, "no class " + std::to_string(id)};
  if (Status s = ValidName(new_name); !s.ok()) return s;
  if (Result<ClassId> other = Find(new_name); other.ok() && *other != id) {
    return {StatusCode::kInvalidArgument,
            "class " + QuotedForMessage(new_name) + " exists; merge the two instead"};
  }
  classes_[id - 1]->name = std::string(new_name);
  return Status::Ok();
}

Status ClassTable::SetColour(ClassId id, Rgb8 colour) {
  if (Get(id) == nullptr) return {StatusCode::kNotFound, "no class " + std::to_string(id)};
  classes_[id - 1]->colour = colour;
  return Status::Ok();
}

Status ClassTable::Merge(ClassId from, ClassId into) {
  if (Get(from) == nullptr) return {StatusCode::kNotFound, "no class " + std::to_string(from)};
  if (Get(into) == nullptr) return {StatusCode::kNotFound, "no class " + std::to_string(into)};
  if (from == into) return {StatusCode::kInvalidArgument, "a class cannot merge into itself"};
  classes_[from - 1].reset();
  return Status::Ok();
}

std::vector<SemanticClass> ClassTable::Classes() const {
  std::vector<SemanticClass> out;
  for (const auto& c : classes_) {
    if (c) out.push_back(*c);
  }
  return out;
}

const char* ProvenanceName(Provenance provenance) {
  switch (provenance) {
    case Provenance::kNone:
      return "none";
    case Provenance::kUser:
      return "user";
    case Provenance::kPropagated:
      return "propagated";
    case Provenance::kPredicted:
      return "predicted";
  }
  return "unknown";
}

bool VoxelLabels::Set(const VoxelKey& key, VoxelLabel label) {
  auto [it, inserted] = labels_.try_emplace(key, label);
  if (inserted) {
    if (IncomingLabelWins(VoxelLabel{}, label)) return true;
    labels_.erase(it);
    return false;
  }
  if (!IncomingLabelWins(it->second, label)) return false;
  it->second = label;
  return true;
}

VoxelLabel VoxelLabels::Get(const VoxelKey& key) const {
  const auto it = labels_.find(key);
  return it == labels_.end() ? VoxelLabel{} : it->second;
}

size_t VoxelLabels::ReplaceClass(ClassId from, ClassId into) {
  size_t changed = 0;
  for (auto& [key, label] : labels_) {
    if (label.class_id == from) {
      label.class_id = into;
      ++changed;
    }
  }
  return changed;
}

size_t VoxelLabels::ClearProvenance(Provenance provenance) {
  return std::erase_if(labels_,
                       [&](const auto& entry) { return entry.second.provenance == provenance; });
}

Status StrokeBook::Add(Stroke stroke) {
  if (stroke.points_W.empty()) {
    return {StatusCode::kInvalidArgument, "stroke " + std::to_string(stroke.id) + " has no points"};
  }
  if (stroke.points_W.size() > 100000) {
    return {StatusCode::kInvalidArgument, "stroke " + std::to_string(stroke.id) + " has " +
                                              std::to_string(stroke.points_W.size()) +
                                              " points (at most 100000)"};
  }
  if (!(stroke.brush_radius_m > 0 && stroke.brush_radius_m <= 2)) {
    return {StatusCode::kInvalidArgument,
            "brush radius " + std::to_string(stroke.brush_radius_m) + " m is not in (0, 2]"};
  }
  for (const Eigen::Vector3f& p : stroke.points_W) {
    if (!p.allFinite()) {
      return {StatusCode::kInvalidArgument,
              "stroke " + std::to_string(stroke.id) + " has a non-finite point"};
    }
  }
  const uint64_t id = stroke.id;
  if (!strokes_.try_emplace(id, std::move(stroke)).second) {
    return {StatusCode::kInvalidArgument, "stroke " + std::to_string(id) + " was already received"};
  }
  return Status::Ok();
}

Result<const Stroke*> StrokeBook::Find(uint64_t id) const {
  const auto it = strokes_.find(id);
  if (it == strokes_.end()) {
    return {StatusCode::kNotFound,
            "unknown stroke " + std::to_string(id) + " (never received, or already removed)"};
  }
  return &it->second;
}

Status StrokeBook::Remove(uint64_t id) {
  if (strokes_.erase(id) == 0) {
    return {StatusCode::kNotFound, "unknown stroke " + std::to_string(id)};
  }
  return Status::Ok();
}

std::vector<VoxelKey> StrokeToVoxels(const Stroke& stroke, const SurfaceVoxelSet& surface,
                                     float voxel_size_m) {
  std::vector<VoxelKey> selected;
  const float r = stroke.brush_radius_m, r2 = r * r;
  for (const Eigen::Vector3f& p : stroke.points_W) {
    const VoxelKey lo = VoxelKeyAt(p - Eigen::Vector3f::Constant(r), voxel_size_m);
    const VoxelKey hi = VoxelKeyAt(p + Eigen::Vector3f::Constant(r), voxel_size_m);
    for (int32_t z = lo.z; z <= hi.z; ++z) {
      for (int32_t y = lo.y; y <= hi.y; ++y) {
        for (int32_t x = lo.x; x <= hi.x; ++x) {
          const VoxelKey key{x, y, z};
          if ((VoxelCentre(key, voxel_size_m) - p).squaredNorm() > r2) continue;
          if (surface.count(key) != 0) selected.push_back(key);
        }
      }
    }
  }
  std::sort(selected.begin(), selected.end());
  selected.erase(std::unique(selected.begin(), selected.end()), selected.end());
  return selected;
}

Result<LabelCommandResult> ApplyLabelCommand(const LabelCommand& command, const StrokeBook& strokes,
                                             const SurfaceVoxelSet& surface, float voxel_size_m,
                                             ClassTable* classes, VoxelLabels* labels) {
  Result<const Stroke*> stroke = strokes.Find(command.stroke_id);
  if (!stroke.ok()) return stroke.status();
  LabelCommandResult result;
  result.class_created = !classes->Find(command.class_name).ok();
  Result<ClassId> id = classes->FindOrCreate(command.class_name);
  if (!id.ok()) return id.status();
  result.class_id = *id;
  result.voxels = StrokeToVoxels(**stroke, surface, voxel_size_m);
  for (const VoxelKey& key : result.voxels) {
    labels->Set(key, VoxelLabel{result.class_id, Provenance::kUser});
  }
  return result;
}

Result<SemanticMode> ParseSemanticMode(std::string_view name) {
  for (SemanticMode mode : {SemanticMode::kAnnotate, SemanticMode::kTrain, SemanticMode::kTest,
                            SemanticMode::kAlwaysOn}) {
    if (name == SemanticModeName(mode)) return mode;
  }
  return {StatusCode::kInvalidArgument,
          "unknown mode '" + std::string(name) + "' (annotate, train, test or always-on)"};
}

const char* SemanticModeName(SemanticMode mode) {
  switch (mode) {
    case SemanticMode::kAnnotate:
      return "annotate";
    case SemanticMode::kTrain:
      return "train";
    case SemanticMode::kTest:
      return "test";
    case SemanticMode::kAlwaysOn:
      return "always-on";
  }
  return "unknown";
}

}  // namespace paintbrush::semantics
