// The semantic pipeline on the map: strokes become user labels and training examples;
// each view's visible surface voxels are described (VOP), classified by the streaming forest that
// trains in the background, weighed by where each class's examples were (GeometryPrior: height
// and facing), smoothed by the mean-field CRF (warm-started from the last view) and
// written to the map's label grid. The modes of the paper decide what runs: annotate (labels
// only), train (labels + learning), test (frozen forest predicts), always-on (both).
// Predictions never become training data and never overwrite a user label (IncomingLabelWins in
// TsdfMap::WriteLabels).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "common/stage_timer.h"
#include "common/status.h"
#include "server/map/tsdf_map.h"
#include "server/semantics/geometry_prior.h"
#include "server/semantics/label_store.h"
#include "server/semantics/mean_field.h"
#include "server/semantics/streaming_forest.h"
#include "server/semantics/vop_features.h"

namespace paintbrush {

struct SemanticMapperOptions {
  semantics::VopOptions vop;
  semantics::StreamingForestOptions forest;
  semantics::BackgroundTrainerOptions trainer;
  semantics::MeanFieldOptions crf;
  // Multiply the forest's posteriors by each class's likelihood at the voxel's height and facing
  // (up·normal), fitted to the class's examples whenever the forest changes (GeometryPrior).
  bool geometry_prior = true;
  semantics::GeometryPriorOptions geometry;
  // Trilinear colour lookups for VOP patches (false: the nearest voxel's colour, one lookup
  // instead of eight).
  bool trilinear_colour = false;
  // Classes that may ever be created (ids are never reused); at most
  // semantics::ClassTable::kMaxClassesLimit.
  int max_classes = 255;
  // Training examples kept per class (a new one replaces a random one when full).
  size_t examples_per_class = 4096;
  // Visible surface voxels in one CRF problem (when the view sees more, an evenly spaced subset
  // whose phase changes with every update).
  size_t crf_voxels = 40000;
  // Of those, voxels whose features are computed and classified per Update: first voxels never
  // predicted, then those whose colour or normal changed since (see below), then those predicted
  // by an older forest, then (at most refresh_budget of them) the rest in turn.
  size_t predict_budget = 8000;
  // Voxels re-predicted per Update although neither they nor the forest changed (their patch's
  // neighbours may have: a surface seen first from afar fills in as the walk comes closer).
  size_t refresh_budget = 1000;
  // A voxel's cached posterior is stale when its fused colour moved by more than this (largest
  // channel change, sRGB in [0, 1]) or its normal turned by more than normal_change_deg since its
  // features were computed. Fusion nudges colours every frame; small drifts are not worth a VOP.
  float colour_change = 0.05f;
  float normal_change_deg = 15.0f;
  // Mean-field updates per Update (the marginals persist between views).
  int crf_iterations = 3;
  // A voxel without a forest posterior gets a propagated label when its marginal reaches this.
  float propagate_min_marginal = 0.6f;
  // Labels written for visible voxels also go to their unlabelled 26 neighbours, as propagated
  // labels: fusion moves the zero crossing by a voxel as views accumulate, and a surface voxel
  // that no view's visibility test admitted (grazing, silhouettes) sits next to one that did;
  // either then carries its neighbour's label until a view predicts it.
  bool label_neighbours = true;

  // INVALID_ARGUMENT naming the first field out of range (sub-options included).
  Status Validate() const;
};

// What one Update() did.
struct SemanticUpdateSummary {
  size_t visible = 0;    // surface voxels in the CRF problem
  size_t predicted = 0;  // of those, classified by the forest in this update
  size_t fixed = 0;      // user-labelled (hard labels in the CRF)
  size_t written = 0;    // predicted/propagated labels written to the map
  size_t changed = 0;    // of `predicted`, voxels whose colour or normal had changed
  int crf_classes = 0;   // the CRF's classes (kNoClass and those in play; see CrfColumns)
  // Stage times: visible voxels and their labels, VOP features, forest, CRF (graph + updates),
  // writing labels; total_ms is the whole call.
  double select_ms = 0, features_ms = 0, predict_ms = 0, crf_ms = 0, write_ms = 0, total_ms = 0;
};

// How a long call reaches the map in slices, so that fusion and views interleave with it: read(fn)
// runs fn with shared access to the map, write(fn) with exclusive access, each slice within the
// stated budget. Between slices others may change the map.
struct SlicedMapAccess {
  std::function<void(const std::function<void()>&)> read, write;
  size_t visits_per_read = SIZE_MAX;    // voxels one read slice may visit
  size_t labels_per_write = SIZE_MAX;   // labels one write slice may write
  size_t examples_per_read = SIZE_MAX;  // voxels one read slice may describe (VOP features)
};

// How Update() lets its caller share the map while it works. Selection, features and the
// forest read the map (and the mapper's posterior cache, which ApplyStroke's write slices
// change); the CRF's problem is then a copy, so the CRF and the labels it gives need no access
// to the map at all; only writing the labels needs exclusive access, a slice at a time.
struct SemanticUpdateLocking {
  // Called once the map and the mapper's shared state have been read for the last time: the
  // caller may give up its shared access here (others may then change the map, and call
  // ApplyStroke and the class commands, between the write slices too).
  std::function<void()> done_reading;
  // Runs fn with exclusive access to the map: one slice of the labels (with their neighbours'
  // propagated labels, at most labels_per_write labels in all).
  std::function<void(const std::function<void()>&)> write;
  size_t labels_per_write = SIZE_MAX;
};

// NOT thread safe: one owner (the map service) serialises calls, and ApplyStroke()/Update() write
// the map's label grid, so they need the same exclusive access as TsdfMap::Fuse(). Owns the
// example store, the background trainer (its thread), the CRF and the class table.
class SemanticMapper {
 public:
  // `map` is not owned and must outlive the mapper. INVALID_ARGUMENT for invalid options.
  static Result<std::unique_ptr<SemanticMapper>> Create(map::TsdfMap* map,
                                                        const SemanticMapperOptions& options);
  ~SemanticMapper();
  SemanticMapper(const SemanticMapper&) = delete;
  SemanticMapper& operator=(const SemanticMapper&) = delete;

  // Starts in kAnnotate (training paused).
  void SetMode(semantics::SemanticMode mode);
  semantics::SemanticMode mode() const { return mode_; }

  // The stroke's surface voxels (centres within the brush radius of a point) get a user label of
  // the named class (created if new) and become training examples of it. INVALID_ARGUMENT for a
  // stroke without points, with a non-finite point or a radius outside (0, 2 m], or a bad name.
  Result<semantics::LabelCommandResult> ApplyStroke(const semantics::Stroke& stroke,
                                                    std::string_view class_name);
  // The same in slices through `access`, called without any access to the map: the class is
  // found or created and the labels written under write(), the stroke's surface voxels found and
  // their examples added under read(). Other calls that need exclusive access may run between
  // slices; Update() may run between and during read slices (they touch nothing it writes).
  Result<semantics::LabelCommandResult> ApplyStroke(const semantics::Stroke& stroke,
                                                    std::string_view class_name,
                                                    const SlicedMapAccess& access);

  // One view (camera, pose and, best, the raycast depth so that hidden voxels are skipped): in
  // test and always-on modes predicts, smooths and writes labels; in the other modes does nothing.
  // With `locking` the caller holds shared access to the map until done_reading, and the labels
  // are written through locking.write (fusion and views wait only for the reads and each write
  // slice); without it the caller holds exclusive access throughout. Labels of classes
  // merged away meanwhile are not written, and user labels always win (IncomingLabelWins).
  // Only one Update runs at a time.
  SemanticUpdateSummary Update(const map::ViewFrustum& view,
                               const SemanticUpdateLocking& locking = {});

  const semantics::ClassTable& classes() const { return classes_; }
  semantics::ClassTable& mutable_classes() { return classes_; }
  const semantics::ExampleStore& examples() const { return *store_; }
  semantics::ExampleStore& mutable_examples() { return *store_; }  // thread safe itself
  semantics::BackgroundTrainer& trainer() { return *trainer_; }
  const SemanticMapperOptions& options() const { return options_; }

 private:
  SemanticMapper(map::TsdfMap* map, const SemanticMapperOptions& options);
  std::vector<float> Features(const std::vector<map::SurfaceVoxel>& voxels,
                              const std::vector<size_t>& which) const;
  // up·normal of a VOP's normal (its 3 floats).
  float Facing(const float* normal) const;
  // The surface voxels within the brush of the stroke's points, sorted by key and unique, found
  // a slice of points at a time under access.read.
  std::vector<map::SurfaceVoxel> StrokeVoxels(const semantics::Stroke& stroke,
                                              const SlicedMapAccess& access) const;
  // geometry_ from the store's examples, unless it was fitted to these already.
  void FitGeometry(int num_classes);

  struct CachedPosterior {
    uint64_t model_generation = 0;
    Eigen::Vector3f rgb, normal_W;  // the voxel's when its features were computed
    std::vector<float> posterior;   // the model's num_classes() floats
  };

  // The stages of Update(), in order.
  // The visible voxels of one CRF problem (at most options_.crf_voxels).
  std::vector<map::SurfaceVoxel> CrfVoxels(const map::ViewFrustum& view);
  // Which voxels (indices into `voxels`) the forest classifies now, within the budgets; sets
  // (*cached)[i] to each voxel's cache entry where it has one, and *changed_predicted to how
  // many chosen voxels had changed.
  std::vector<size_t> ChoosePredictions(const std::vector<map::SurfaceVoxel>& voxels,
                                        const std::vector<semantics::VoxelKey>& keys,
                                        const std::vector<semantics::VoxelLabel>& current,
                                        std::vector<CachedPosterior*>* cached,
                                        size_t* changed_predicted);
  // Features, forest and geometry prior for `predict`, into the cache (and `cached`); the
  // features and forest times into `summary`.
  void PredictPosteriors(const semantics::ForestModel& model,
                         const std::vector<map::SurfaceVoxel>& voxels,
                         const std::vector<size_t>& predict, std::vector<CachedPosterior*>* cached,
                         SemanticUpdateSummary* summary, Stopwatch* watch);
  // The classes in play for the CRF (its columns, ascending, kNoClass first).
  std::vector<semantics::ClassId> CrfColumns(
      const std::vector<semantics::VoxelLabel>& current) const;
  // The CRF problem of the voxels on those columns: cached posteriors as unaries ("no idea"
  // without one), user labels fixed (counted in *fixed).
  semantics::MeanFieldProblem CrfProblem(const std::vector<map::SurfaceVoxel>& voxels,
                                         const std::vector<semantics::VoxelKey>& keys,
                                         const std::vector<semantics::VoxelLabel>& current,
                                         const std::vector<CachedPosterior*>& cached,
                                         const std::vector<semantics::ClassId>& columns,
                                         std::vector<bool>* has_posterior, size_t* fixed) const;
  // The labels the CRF's marginals give the voxels no user labelled.
  std::vector<std::pair<semantics::VoxelKey, semantics::VoxelLabel>> LabelsFromCrf(
      const std::vector<semantics::VoxelKey>& keys,
      const std::vector<semantics::VoxelLabel>& current, const std::vector<bool>& has_posterior,
      const std::vector<semantics::ClassId>& columns) const;
  // Writes the labels of live classes (and, with label_neighbours, propagated labels for their
  // unlabelled neighbours first), in slices through `locking`; returns how many of `labels`
  // were applied.
  size_t WriteViewLabels(
      const std::vector<std::pair<semantics::VoxelKey, semantics::VoxelLabel>>& labels,
      const SemanticUpdateLocking& locking);
  // One slice of that, with exclusive access.
  size_t WriteViewLabelSlice(
      std::span<const std::pair<semantics::VoxelKey, semantics::VoxelLabel>> slice);

  const SemanticMapperOptions options_;
  const int feature_dim_;
  const semantics::VopLayout vop_layout_;  // where a VOP's normal, height and column top are
  map::TsdfMap* const map_;
  semantics::SemanticMode mode_ = semantics::SemanticMode::kAnnotate;
  semantics::ClassTable classes_;
  std::unique_ptr<semantics::ExampleStore> store_;         // before trainer_: it reads the store
  std::unique_ptr<semantics::BackgroundTrainer> trainer_;  // owns the training thread
  semantics::MeanFieldCrf crf_;
  // The forest's latest posterior per voxel, so that a voxel keeps its unary between the updates
  // that re-predict it.
  std::unordered_map<semantics::VoxelKey, CachedPosterior, semantics::VoxelKeyHash> posteriors_;
  std::shared_ptr<const semantics::ForestModel> last_model_;
  std::vector<semantics::ClassId> model_classes_;  // last_model_'s PredictableClasses()
  semantics::GeometryPrior geometry_;              // fitted to the examples when the model changes
  uint64_t geometry_version_ = ~uint64_t{0};       // the store's version geometry_ was fitted to
  uint64_t model_generation_ = 0;
  size_t rotation_ = 0;   // where the round of re-predicting fresh voxels continues
  uint64_t updates_ = 0;  // Update() calls that predicted (the phase of the CRF subset)
};

}  // namespace paintbrush
