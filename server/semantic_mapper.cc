// SemanticMapper: strokes → user labels + examples; views → features, forest, CRF, labels.
#include "server/semantic_mapper.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "common/stage_timer.h"
#include "server/map_colour_source.h"

namespace paintbrush {

using semantics::ClassId;
using semantics::Provenance;
using semantics::SemanticMode;
using semantics::VoxelKey;
using semantics::VoxelLabel;

namespace {

// INVALID_ARGUMENT for a stroke without points or with too many, a non-finite point or a radius
// outside (0, 2 m].
Status ValidStroke(const semantics::Stroke& stroke) {
  if (stroke.points_W.empty() || stroke.points_W.size() > 100000) {
    return Status(StatusCode::kInvalidArgument,
                  "stroke " + std::to_string(stroke.id) + " must have 1 to 100000 points");
  }
  for (const Eigen::Vector3f& p : stroke.points_W) {
    if (!p.allFinite()) {
      return Status(StatusCode::kInvalidArgument,
                    "stroke " + std::to_string(stroke.id) + " has a non-finite point");
    }
  }
  if (!(stroke.brush_radius_m > 0 && stroke.brush_radius_m <= 2.0f)) {
    return Status(StatusCode::kInvalidArgument,
                  "stroke " + std::to_string(stroke.id) + ": brush radius must be in (0, 2] m");
  }
  return Status::Ok();
}

}  // namespace

Status SemanticMapperOptions::Validate() const {
  if (Status s = semantics::Validate(vop); !s.ok()) return s;
  if (Status s = semantics::Validate(forest); !s.ok()) return s;
  if (Status s = semantics::Validate(crf); !s.ok()) return s;
  if (Status s = semantics::Validate(geometry); !s.ok()) return s;
  const auto bad = [](const char* field, const char* range) {
    return Status(StatusCode::kInvalidArgument,
                  std::string("semantic mapper option ") + field + " must be " + range);
  };
  if (max_classes < 1 || max_classes > semantics::ClassTable::kMaxClassesLimit)
    return bad("max_classes", "in [1, 1023]");
  if (examples_per_class < 1 || examples_per_class > 1000000)
    return bad("examples_per_class", "in [1, 1e6]");
  if (crf_voxels < 1 || crf_voxels > 10000000) return bad("crf_voxels", "in [1, 1e7]");
  if (predict_budget > crf_voxels) return bad("predict_budget", "at most crf_voxels");
  if (refresh_budget > predict_budget) return bad("refresh_budget", "at most predict_budget");
  if (!(colour_change >= 0 && colour_change <= 1)) return bad("colour_change", "in [0, 1]");
  if (!(normal_change_deg >= 0 && normal_change_deg <= 180))
    return bad("normal_change_deg", "in [0, 180]");
  if (crf_iterations < 0 || crf_iterations > 100) return bad("crf_iterations", "in [0, 100]");
  if (!(propagate_min_marginal > 0 && propagate_min_marginal <= 1))
    return bad("propagate_min_marginal", "in (0, 1]");
  return Status::Ok();
}

Result<std::unique_ptr<SemanticMapper>> SemanticMapper::Create(
    map::TsdfMap* map, const SemanticMapperOptions& options) {
  if (map == nullptr) return Status(StatusCode::kInvalidArgument, "semantic mapper needs a map");
  if (Status s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<SemanticMapper>(new SemanticMapper(map, options));
}

SemanticMapper::SemanticMapper(map::TsdfMap* map, const SemanticMapperOptions& options)
    : options_(options),
      feature_dim_(semantics::VopFeatureSize(options.vop)),
      vop_layout_(semantics::VopLayoutOf(options.vop)),
      map_(map),
      classes_(options.max_classes),
      store_(std::make_unique<semantics::ExampleStore>(feature_dim_, options.examples_per_class)),
      trainer_(std::make_unique<semantics::BackgroundTrainer>(options.forest, store_.get(),
                                                              options.trainer)),
      crf_(options.crf) {
  trainer_->SetTraining(semantics::LearnsIn(mode_));
}

SemanticMapper::~SemanticMapper() = default;  // trainer_ (declared after store_) stops first

float SemanticMapper::Facing(const float* normal) const {
  return options_.vop.up_W.normalized().dot(Eigen::Vector3f(normal[0], normal[1], normal[2]));
}

void SemanticMapper::FitGeometry(int num_classes) {
  // The examples are all it depends on: unchanged examples give the same fit.
  const uint64_t version = store_->version();
  if (version == geometry_version_ && num_classes == geometry_.num_classes()) return;
  geometry_version_ = version;
  const semantics::VopLayout& l = vop_layout_;
  // Columns 0-2 the normal, 3 the height, 4 the column top.
  const std::array<int, 5> dims = {l.normal, l.normal + 1, l.normal + 2, l.height, l.top};
  std::vector<float> values;
  std::vector<ClassId> labels;
  store_->Columns(dims, &values, &labels);
  std::vector<float> heights(labels.size()), facings(labels.size()), tops(labels.size());
  for (size_t i = 0; i < labels.size(); ++i) {
    const float* row = &values[dims.size() * i];
    facings[i] = Facing(row);
    heights[i] = row[3];
    tops[i] = row[4];
  }
  geometry_ = semantics::GeometryPrior(options_.geometry);
  geometry_.Fit(heights, facings, tops, labels, num_classes);
}

void SemanticMapper::SetMode(SemanticMode mode) {
  mode_ = mode;
  trainer_->SetTraining(semantics::LearnsIn(mode));
}

std::vector<float> SemanticMapper::Features(const std::vector<map::SurfaceVoxel>& voxels,
                                            const std::vector<size_t>& which) const {
  std::vector<semantics::SurfacePoint> points;
  points.reserve(which.size());
  for (size_t i : which) points.push_back({voxels[i].centre_W, voxels[i].normal_W});
  std::vector<float> features(points.size() * static_cast<size_t>(feature_dim_));
  const MapColourSource colours(*map_, options_.trilinear_colour);
  semantics::ComputeVops(colours, points, options_.vop, features.data());
  return features;
}

Result<semantics::LabelCommandResult> SemanticMapper::ApplyStroke(const semantics::Stroke& stroke,
                                                                  std::string_view class_name) {
  // The caller holds exclusive access throughout: one slice of everything.
  const auto now = [](const std::function<void()>& fn) { fn(); };
  return ApplyStroke(stroke, class_name, SlicedMapAccess{now, now});
}

Result<semantics::LabelCommandResult> SemanticMapper::ApplyStroke(const semantics::Stroke& stroke,
                                                                  std::string_view class_name,
                                                                  const SlicedMapAccess& access) {
  if (Status s = ValidStroke(stroke); !s.ok()) return s;
  // 1. The class, found or created.
  bool existed = false;
  Result<ClassId> class_id = semantics::kNoClass;
  access.write([&] {
    existed = classes_.Find(class_name).ok();
    class_id = classes_.FindOrCreate(class_name);
  });
  if (!class_id.ok()) return class_id.status();
  semantics::LabelCommandResult result;
  result.class_id = *class_id;
  result.class_created = !existed;

  // 2. The stroke's surface voxels, a slice of points at a time.
  const std::vector<map::SurfaceVoxel> voxels = StrokeVoxels(stroke, access);
  result.voxels.reserve(voxels.size());
  for (const map::SurfaceVoxel& v : voxels) result.voxels.push_back(v.key);

  // 3. Their user labels, a slice at a time.
  const size_t per_write = std::max<size_t>(1, access.labels_per_write);
  for (size_t begin = 0; begin < voxels.size(); begin += per_write) {
    const size_t end = std::min(voxels.size(), begin + per_write);
    std::vector<std::pair<VoxelKey, VoxelLabel>> labels;
    labels.reserve(end - begin);
    for (size_t i = begin; i < end; ++i)
      labels.push_back({voxels[i].key, {*class_id, Provenance::kUser}});
    access.write([&] {
      for (size_t i = begin; i < end; ++i) posteriors_.erase(voxels[i].key);
      map_->WriteLabels(labels);
    });
  }

  // 4. Their examples (features read the map's colours), a slice at a time.
  const size_t per_read = std::max<size_t>(1, access.examples_per_read);
  for (size_t begin = 0; begin < voxels.size(); begin += per_read) {
    std::vector<size_t> which(std::min(voxels.size(), begin + per_read) - begin);
    for (size_t k = 0; k < which.size(); ++k) which[k] = begin + k;
    access.read([&] {
      const std::vector<float> features = Features(voxels, which);
      for (size_t k = 0; k < which.size(); ++k) {
        store_->Add(voxels[which[k]].key, &features[k * static_cast<size_t>(feature_dim_)],
                    *class_id);
      }
    });
  }
  return result;
}

std::vector<map::SurfaceVoxel> SemanticMapper::StrokeVoxels(const semantics::Stroke& stroke,
                                                            const SlicedMapAccess& access) const {
  // Each point visits the voxels of its brush's bounding cube.
  const double side = std::floor(2.0 * stroke.brush_radius_m / map_->options().voxel_size_m) + 1.0;
  const double per_point = side * side * side;
  const size_t points_per_read = static_cast<size_t>(
      std::clamp(static_cast<double>(access.visits_per_read) / per_point, 1.0, 1e9));
  std::vector<map::SurfaceVoxel> voxels;
  const std::span<const Eigen::Vector3f> points(stroke.points_W);
  for (size_t begin = 0; begin < points.size(); begin += points_per_read) {
    const size_t count = std::min(points_per_read, points.size() - begin);
    access.read([&] {
      const std::vector<map::SurfaceVoxel> near =
          map_->SurfaceVoxelsNear(points.subspan(begin, count), stroke.brush_radius_m);
      voxels.insert(voxels.end(), near.begin(), near.end());
    });
  }
  const auto by_key = [](const map::SurfaceVoxel& a, const map::SurfaceVoxel& b) {
    return a.key < b.key;
  };
  std::stable_sort(voxels.begin(), voxels.end(), by_key);
  voxels.erase(std::unique(voxels.begin(), voxels.end(),
                           [](const map::SurfaceVoxel& a, const map::SurfaceVoxel& b) {
                             return a.key == b.key;
                           }),
               voxels.end());
  return voxels;
}

SemanticUpdateSummary SemanticMapper::Update(const map::ViewFrustum& view,
                                             const SemanticUpdateLocking& locking) {
  SemanticUpdateSummary summary;
  if (!semantics::PredictsIn(mode_)) return summary;
  const std::shared_ptr<const semantics::ForestModel> model = trainer_->Model();
  if (model->num_classes() == 0 || model->feature_dim() != feature_dim_) return summary;
  if (model != last_model_) {
    last_model_ = model;
    ++model_generation_;
    model_classes_ = model->PredictableClasses();
    if (options_.geometry_prior) FitGeometry(model->num_classes());
  }
  Stopwatch total, watch;
  const std::vector<map::SurfaceVoxel> voxels = CrfVoxels(view);
  summary.visible = voxels.size();
  if (voxels.empty()) return summary;
  std::vector<VoxelKey> keys(voxels.size());
  for (size_t i = 0; i < voxels.size(); ++i) keys[i] = voxels[i].key;
  const std::vector<VoxelLabel> current = map_->ReadLabels(keys);
  summary.select_ms = watch.ElapsedMs();
  watch.Restart();

  // 1. The forest classifies some of the voxels; the others keep their cached posteriors.
  std::vector<CachedPosterior*> cached(voxels.size(), nullptr);
  const std::vector<size_t> predict =
      ChoosePredictions(voxels, keys, current, &cached, &summary.changed);
  summary.predicted = predict.size();
  if (!predict.empty()) PredictPosteriors(*model, voxels, predict, &cached, &summary, &watch);

  // 2. The CRF over every visible voxel: forest posteriors (or "no idea"), user labels fixed,
  // on the classes in play only.
  const std::vector<ClassId> columns = CrfColumns(current);
  summary.crf_classes = static_cast<int>(columns.size());
  std::vector<bool> has_posterior;
  semantics::MeanFieldProblem problem =
      CrfProblem(voxels, keys, current, cached, columns, &has_posterior, &summary.fixed);
  cached.clear();  // pointers into posteriors_, which others may change from here
  if (locking.done_reading) locking.done_reading();
  if (!crf_.SetProblem(std::move(problem)).ok()) return summary;
  crf_.Iterate(options_.crf_iterations);
  std::vector<std::pair<VoxelKey, VoxelLabel>> labels =
      LabelsFromCrf(keys, current, has_posterior, columns);
  summary.crf_ms = watch.ElapsedMs();
  watch.Restart();

  // 3. The labels, written to the map.
  summary.written = WriteViewLabels(labels, locking);
  summary.write_ms = watch.ElapsedMs();
  summary.total_ms = total.ElapsedMs();
  return summary;
}

std::vector<map::SurfaceVoxel> SemanticMapper::CrfVoxels(const map::ViewFrustum& view) {
  // Every visible voxel, or an evenly spaced subset whose phase moves with each update, so that
  // over a few views every visible voxel is in a problem.
  std::vector<map::SurfaceVoxel> voxels =
      map_->SurfaceVoxels(std::numeric_limits<size_t>::max(), view);
  if (voxels.size() > options_.crf_voxels) {
    const size_t stride = (voxels.size() + options_.crf_voxels - 1) / options_.crf_voxels;
    const size_t phase = updates_ % stride;
    std::vector<map::SurfaceVoxel> subset;
    subset.reserve(options_.crf_voxels);
    for (size_t i = phase; i < voxels.size() && subset.size() < options_.crf_voxels; i += stride) {
      subset.push_back(voxels[i]);
    }
    voxels = std::move(subset);
  }
  ++updates_;
  return voxels;
}

std::vector<size_t> SemanticMapper::ChoosePredictions(const std::vector<map::SurfaceVoxel>& voxels,
                                                      const std::vector<VoxelKey>& keys,
                                                      const std::vector<VoxelLabel>& current,
                                                      std::vector<CachedPosterior*>* cached,
                                                      size_t* changed_predicted) {
  // Never predicted, then changed (colour or normal), then predicted by an older forest, then
  // a few of the rest in turn. User-labelled voxels are never predicted.
  const float min_normal_cos =
      std::cos(options_.normal_change_deg * static_cast<float>(M_PI) / 180.0f);
  std::vector<size_t> unseen, changed, stale, fresh;
  for (size_t i = 0; i < voxels.size(); ++i) {
    if (current[i].provenance == Provenance::kUser) continue;
    const auto it = posteriors_.find(keys[i]);
    // References into an unordered_map stay valid as it grows.
    if (it != posteriors_.end()) (*cached)[i] = &it->second;
    if (it == posteriors_.end()) {
      unseen.push_back(i);
    } else if ((it->second.rgb - voxels[i].rgb).cwiseAbs().maxCoeff() > options_.colour_change ||
               it->second.normal_W.dot(voxels[i].normal_W) < min_normal_cos) {
      changed.push_back(i);
    } else if (it->second.model_generation != model_generation_) {
      stale.push_back(i);
    } else {
      fresh.push_back(i);
    }
  }
  std::vector<size_t> predict;
  predict.reserve(options_.predict_budget);
  for (const std::vector<size_t>* group : {&unseen, &changed, &stale}) {
    for (size_t i : *group) {
      if (predict.size() >= options_.predict_budget) break;
      predict.push_back(i);
    }
  }
  *changed_predicted =
      std::min(changed.size(), predict.size() - std::min(predict.size(), unseen.size()));
  const size_t refresh =
      std::min({options_.refresh_budget, fresh.size(), options_.predict_budget - predict.size()});
  for (size_t n = 0; n < refresh; ++n) {
    predict.push_back(fresh[(rotation_ + n) % fresh.size()]);
  }
  rotation_ += refresh;
  return predict;
}

void SemanticMapper::PredictPosteriors(const semantics::ForestModel& model,
                                       const std::vector<map::SurfaceVoxel>& voxels,
                                       const std::vector<size_t>& predict,
                                       std::vector<CachedPosterior*>* cached,
                                       SemanticUpdateSummary* summary, Stopwatch* watch) {
  const int model_classes = model.num_classes();
  const std::vector<float> features = Features(voxels, predict);
  summary->features_ms = watch->ElapsedMs();
  watch->Restart();
  std::vector<float> posteriors = model.Predict(features.data(), predict.size());
  if (options_.geometry_prior) {
    const size_t dim = static_cast<size_t>(feature_dim_);
    for (size_t n = 0; n < predict.size(); ++n) {
      const float* f = &features[n * dim];
      geometry_.Apply(f[vop_layout_.height], Facing(f + vop_layout_.normal), f[vop_layout_.top],
                      std::span(posteriors).subspan(n * model_classes, model_classes));
    }
  }
  for (size_t n = 0; n < predict.size(); ++n) {
    const map::SurfaceVoxel& voxel = voxels[predict[n]];
    CachedPosterior& entry = posteriors_[voxel.key];
    entry.model_generation = model_generation_;
    entry.rgb = voxel.rgb;
    entry.normal_W = voxel.normal_W;
    entry.posterior.assign(posteriors.begin() + n * model_classes,
                           posteriors.begin() + (n + 1) * model_classes);
    (*cached)[predict[n]] = &entry;
  }
  summary->predict_ms = watch->ElapsedMs();
  watch->Restart();
}

std::vector<ClassId> SemanticMapper::CrfColumns(const std::vector<VoxelLabel>& current) const {
  // kNoClass, the classes the forest can predict, and those painted on these voxels: a class
  // without examples or user labels here cannot win a voxel, so it costs the CRF nothing (a
  // client that creates the allowed 255 classes would otherwise make every update ~30x dearer).
  std::vector<bool> in_play(static_cast<size_t>(classes_.id_bound()), false);
  in_play[semantics::kNoClass] = true;
  for (const ClassId c : model_classes_) {
    if (c < in_play.size()) in_play[c] = true;
  }
  for (const VoxelLabel& label : current) {
    if (label.provenance == Provenance::kUser && label.class_id < in_play.size()) {
      in_play[label.class_id] = true;
    }
  }
  std::vector<ClassId> columns;
  for (size_t c = 0; c < in_play.size(); ++c) {
    if (in_play[c]) columns.push_back(static_cast<ClassId>(c));
  }
  return columns;
}

semantics::MeanFieldProblem SemanticMapper::CrfProblem(
    const std::vector<map::SurfaceVoxel>& voxels, const std::vector<VoxelKey>& keys,
    const std::vector<VoxelLabel>& current, const std::vector<CachedPosterior*>& cached,
    const std::vector<ClassId>& columns, std::vector<bool>* has_posterior, size_t* fixed) const {
  const int num_classes = static_cast<int>(columns.size());
  std::vector<int> column_of(static_cast<size_t>(columns.back()) + 1, -1);
  for (size_t j = 0; j < columns.size(); ++j) column_of[columns[j]] = static_cast<int>(j);
  semantics::MeanFieldProblem problem;
  problem.num_classes = num_classes;
  problem.classes = columns;
  problem.keys = keys;
  problem.positions_W.reserve(voxels.size());
  problem.colours.reserve(voxels.size());
  problem.normals_W.reserve(voxels.size());
  problem.unaries.assign(voxels.size() * num_classes, 1.0f / static_cast<float>(num_classes));
  problem.fixed_labels.assign(voxels.size(), semantics::kNoClass);
  has_posterior->assign(voxels.size(), false);
  for (size_t i = 0; i < voxels.size(); ++i) {
    problem.positions_W.push_back(voxels[i].centre_W);
    problem.colours.push_back(semantics::RgbToLab(voxels[i].rgb));
    problem.normals_W.push_back(voxels[i].normal_W);
    if (current[i].provenance == Provenance::kUser && current[i].class_id < column_of.size() &&
        column_of[current[i].class_id] > 0) {
      problem.fixed_labels[i] = static_cast<ClassId>(column_of[current[i].class_id]);
      ++*fixed;
      continue;
    }
    if (cached[i] == nullptr) continue;
    (*has_posterior)[i] = true;
    float* row = &problem.unaries[i * num_classes];
    const std::vector<float>& posterior = cached[i]->posterior;
    for (int j = 0; j < num_classes; ++j) {
      row[j] = columns[j] < posterior.size() ? posterior[columns[j]] : 0.0f;
    }
  }
  return problem;
}

std::vector<std::pair<VoxelKey, VoxelLabel>> SemanticMapper::LabelsFromCrf(
    const std::vector<VoxelKey>& keys, const std::vector<VoxelLabel>& current,
    const std::vector<bool>& has_posterior, const std::vector<ClassId>& columns) const {
  // Predicted where the forest spoke, propagated where only the neighbours did.
  std::vector<std::pair<VoxelKey, VoxelLabel>> labels;
  labels.reserve(keys.size());
  for (size_t i = 0; i < keys.size(); ++i) {
    if (current[i].provenance == Provenance::kUser) continue;
    const float* q = crf_.marginal(i);
    const size_t best = std::max_element(q, q + columns.size()) - q;
    if (columns[best] == semantics::kNoClass) continue;
    if (has_posterior[i]) {
      labels.push_back({keys[i], {columns[best], Provenance::kPredicted}});
    } else if (q[best] >= options_.propagate_min_marginal) {
      labels.push_back({keys[i], {columns[best], Provenance::kPropagated}});
    }
  }
  return labels;
}

size_t SemanticMapper::WriteViewLabels(const std::vector<std::pair<VoxelKey, VoxelLabel>>& labels,
                                       const SemanticUpdateLocking& locking) {
  if (!locking.write) return WriteViewLabelSlice(labels);
  // A slice writes its own labels and up to 26 neighbours' each.
  const size_t per_slice =
      std::max<size_t>(1, locking.labels_per_write / (options_.label_neighbours ? 27 : 1));
  size_t written = 0;
  for (size_t begin = 0; begin < labels.size(); begin += per_slice) {
    const auto slice = std::span(labels).subspan(begin, std::min(per_slice, labels.size() - begin));
    locking.write([&] { written += WriteViewLabelSlice(slice); });
  }
  return written;
}

size_t SemanticMapper::WriteViewLabelSlice(std::span<const std::pair<VoxelKey, VoxelLabel>> slice) {
  // A class merged away since the labels were decided (its voxels now carry the class it was
  // merged into) must not come back.
  std::vector<std::pair<VoxelKey, VoxelLabel>> labels;
  labels.reserve(slice.size());
  for (const auto& entry : slice) {
    if (classes_.Get(entry.second.class_id) != nullptr) labels.push_back(entry);
  }
  if (!options_.label_neighbours) return map_->WriteLabels(labels);
  // The 26 neighbours of each labelled voxel, where still unlabelled.
  std::vector<VoxelKey> around;
  std::vector<ClassId> around_class;
  around.reserve(26 * labels.size());
  around_class.reserve(26 * labels.size());
  for (const auto& [key, label] : labels) {
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          around.push_back({key.x + dx, key.y + dy, key.z + dz});
          around_class.push_back(label.class_id);
        }
      }
    }
  }
  const std::vector<VoxelLabel> around_labels = map_->ReadLabels(around);
  const size_t own = labels.size();
  for (size_t k = 0; k < around.size(); ++k) {
    if (around_labels[k].provenance != Provenance::kNone) continue;
    labels.push_back({around[k], {around_class[k], Provenance::kPropagated}});
  }
  // Neighbours first, so that a visible voxel predicted now keeps its own label. A neighbour
  // that two labelled voxels claim takes the first claim's class: within the slice, by writing
  // the claims last to first; across slices, because a later slice sees it labelled.
  std::reverse(labels.begin() + static_cast<std::ptrdiff_t>(own), labels.end());
  map_->WriteLabels(std::span(labels).subspan(own));
  return map_->WriteLabels(std::span(labels).first(own));
}

}  // namespace paintbrush
