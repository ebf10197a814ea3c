#include "server/semantics/forest_serial.h"

#include <algorithm>
#include <string>
#include <vector>

#include "server/semantics/class_name.h"

namespace paintbrush::semantics {
namespace {

uint32_t PackRgb(Rgb8 c) { return (uint32_t{c.r} << 16) | (uint32_t{c.g} << 8) | c.b; }
Rgb8 UnpackRgb(uint32_t v) {
  return Rgb8{static_cast<uint8_t>((v >> 16) & 0xff), static_cast<uint8_t>((v >> 8) & 0xff),
              static_cast<uint8_t>(v & 0xff)};
}

}  // namespace

void ClassesToProto(const ClassTable& classes,
                    google::protobuf::RepeatedPtrField<proto::PersistedClass>* out) {
  for (int id = 1; id <= classes.created(); ++id) {
    proto::PersistedClass* c = out->Add();
    c->set_id(static_cast<uint32_t>(id));
    const SemanticClass* live = classes.Get(static_cast<ClassId>(id));
    if (live == nullptr) {
      c->set_merged_away(true);
      continue;
    }
    c->set_name(live->name);
    c->set_rgb(PackRgb(live->colour));
  }
}

Result<ClassTable> ClassesFromProto(
    const google::protobuf::RepeatedPtrField<proto::PersistedClass>& in, int max_classes) {
  ClassTable table(max_classes);
  std::vector<ClassId> gaps;
  for (int i = 0; i < in.size(); ++i) {
    const proto::PersistedClass& c = in[i];
    if (c.id() != static_cast<uint32_t>(i + 1)) {
      return Status(StatusCode::kInvalidArgument,
                    "class " + std::to_string(c.id()) + " is out of order in the snapshot");
    }
    // A merged-away id is created under a placeholder name and merged into a live class at the
    // end, so that its id stays taken.
    const std::string name = c.merged_away() ? "/merged-away-" + std::to_string(c.id()) : c.name();
    Result<ClassId> id = table.FindOrCreate(name);
    if (!id.ok()) return id.status();
    if (*id != c.id()) {
      return Status(StatusCode::kInvalidArgument,
                    "class " + QuotedForMessage(name) + " is listed twice in the snapshot");
    }
    if (c.merged_away()) {
      gaps.push_back(*id);
    } else if (Status s = table.SetColour(*id, UnpackRgb(c.rgb())); !s.ok()) {
      return s;
    }
  }
  const std::vector<SemanticClass> live = table.Classes();
  for (ClassId gap : gaps) {
    const auto into = std::find_if(live.begin(), live.end(), [&](const SemanticClass& c) {
      return std::find(gaps.begin(), gaps.end(), c.id) == gaps.end();
    });
    if (into == live.end()) {
      return Status(StatusCode::kInvalidArgument, "the snapshot's classes are all merged away");
    }
    if (Status s = table.Merge(gap, into->id); !s.ok()) return s;
  }
  return table;
}

void ExamplesToProto(const ExampleStore& store, proto::PersistedExamples* out) {
  std::vector<VoxelKey> keys;
  std::vector<float> features;
  std::vector<ClassId> labels;
  store.Export(&keys, &features, &labels);
  out->set_feature_dim(store.feature_dim());
  out->mutable_keys()->Reserve(static_cast<int>(3 * keys.size()));
  for (const VoxelKey& k : keys) {
    out->add_keys(k.x);
    out->add_keys(k.y);
    out->add_keys(k.z);
  }
  out->mutable_features()->Add(features.begin(), features.end());
  for (ClassId label : labels) out->add_labels(label);
}

Status ExamplesFromProto(const proto::PersistedExamples& in, ExampleStore* store) {
  const size_t n = static_cast<size_t>(in.labels_size());
  const size_t dim = static_cast<size_t>(store->feature_dim());
  if (in.feature_dim() != store->feature_dim() || static_cast<size_t>(in.keys_size()) != 3 * n ||
      static_cast<size_t>(in.features_size()) != dim * n) {
    return {StatusCode::kInvalidArgument,
            "the snapshot's examples do not fit the forest (feature size " +
                std::to_string(in.feature_dim()) + ", expected " + std::to_string(dim) + ")"};
  }
  for (size_t i = 0; i < n; ++i) {
    if (in.labels(static_cast<int>(i)) == kNoClass || in.labels(static_cast<int>(i)) > 0xffff) {
      return {StatusCode::kInvalidArgument, "a snapshot example has no valid class"};
    }
  }
  for (size_t i = 0; i < n; ++i) {
    const int k = static_cast<int>(3 * i);
    const VoxelKey key{in.keys(k), in.keys(k + 1), in.keys(k + 2)};
    store->Add(key, in.features().data() + i * dim,
               static_cast<ClassId>(in.labels(static_cast<int>(i))));
  }
  return Status::Ok();
}

}  // namespace paintbrush::semantics
