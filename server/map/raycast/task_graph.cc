// TsdfMap::Raycast and its task graph: renders the zero crossing of the TSDF from a camera pose on
// both cores, each task run as soon as the rows it reads are final. Tasks of two kinds:
//   band k (kBandRows rows): the depth bounds of its rays (bounds.h), then the march of its tile
//     corners' rays (every kBandRows-th pixel of every kBandRows-th row, march.h);
//   tile row k (the pixel rows between two rows of corners): the other rays, from its tiles'
//     corners (tile_filler.h), then the shading of its rows that are final (shading.h).
// A tile row waits for the bands it spans; neighbouring tile rows share their edge row, so an odd
// one also waits for the even ones either side. Without prediction every ray of a band is marched
// and the shading follows all bands. The raycaster's only OpenVDB translation unit: it holds the
// accessors, the march and the colour lookup (docs/raycaster.md explains the whole).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <memory>
#include <numeric>
#include <utility>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_for_each.h>

#include "server/map/raycast/bounds.h"
#include "server/map/raycast/bricks_in_view.h"
#include "server/map/raycast/march.h"
#include "server/map/raycast/ray_frame.h"
#include "server/map/raycast/shading.h"
#include "server/map/raycast/tile_filler.h"
#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace raycast {
namespace {

// The grey of surface voxels without a colour.
const int32_t kUncoloured = PackBgr(170, 170, 170);

// The grids a raycast reads, and the arena that bounds its worker threads.
struct GridRefs {
  const TsdfGrid& tsdf;
  const WeightGrid& weight;
  const ColourGrid& colour;
  const std::unordered_map<uint64_t, SurfaceBricks>& surface_bricks;
  tbb::task_arena& arena;
};

// Buffers of one Raycast() call (all of them written before they are read), kept per calling
// thread across calls: fresh megabyte buffers cost a page fault per 4 KiB.
struct RaycastScratch {
  std::vector<DepthInterval> bounds;  // per 2x2 block of pixels
  // Whether the depth image holds the pixel's result: bools, not bytes, whose stores the compiler
  // must assume alias every member and local the filler reads.
  std::unique_ptr<bool[]> known;
  size_t known_size = 0;
};

// A caster per worker thread for the whole call, so that its caches stay warm from task to task.
struct ThreadCaster {
  ThreadCaster(const TsdfGrid& tsdf, const WeightGrid& weight, const RayFrame& frame)
      : acc(tsdf.getConstAccessor()),
        weight_acc(weight.getConstAccessor()),
        caster(frame, acc, weight_acc) {}
  TsdfGrid::ConstAccessor acc;
  WeightGrid::ConstAccessor weight_acc;
  RayCaster caster;  // refers to the accessors: never moved
};

// The constants of a raycast from T_W_C shared by all rays.
RayFrame MakeRayFrame(const PinholeCamera& cam, const Eigen::Isometry3f& T_W_C,
                      const TsdfMapOptions& map_options, const RaycastOptions& options) {
  const float voxel = static_cast<float>(map_options.voxel_size_m);
  const float inv_voxel = 1.0f / voxel;
  const float trunc = static_cast<float>(map_options.truncation_m());
  const float fx = static_cast<float>(cam.fx), fy = static_cast<float>(cam.fy);
  const float cx = static_cast<float>(cam.cx), cy = static_cast<float>(cam.cy);
  const Eigen::Matrix3f R_W_C = T_W_C.linear();
  RayFrame f;
  f.fx = fx, f.fy = fy, f.cx = cx, f.cy = cy;
  f.voxel = voxel;
  f.trunc = trunc;
  f.near_clip = static_cast<float>(std::max(0.01, map_options.min_depth_m * 0.5));
  f.far_clip = static_cast<float>(options.max_range_m);
  f.min_weight = static_cast<float>(options.min_weight);
  // A ray may leave its last brick by this much before it sees the far side of a crossing.
  f.max_step_m = std::max(0.9f * trunc, 0.5f * voxel);
  f.origin_i = T_W_C.translation() * inv_voxel;
  f.ray_a = R_W_C * Eigen::Vector3f(-cx / fx, -cy / fy, 1.0f) * inv_voxel;
  f.ray_du = R_W_C.col(0) * (inv_voxel / fx);
  f.ray_dv = R_W_C.col(1) * (inv_voxel / fy);
  return f;
}

// Whether column or row i of n holds tile corners: every kBandRows-th one, and the last.
bool IsCorner(int i, int n) { return i % kBandRows == 0 || i == n - 1; }

// Which task waits for which: tasks [0, bands) are the bands, bands + k is tile row k. Built once
// per call; `pending` counts down as prerequisites finish.
struct TaskGraph {
  std::vector<std::vector<int>> dependents;  // per task, the tasks waiting for it
  std::unique_ptr<std::atomic<int>[]> pending;
};

// The tasks of one Raycast() call and what they share. Each task runs on one worker thread's
// caster; tasks that run at the same time write disjoint rows (see TaskGraph).
class ViewTasks {
 public:
  ViewTasks(const GridRefs& grids, const PinholeCamera& cam, const RayFrame& frame,
            const Eigen::Isometry3f& T_W_C, const std::vector<BrickInView>& bricks, bool predict,
            RenderedView* view)
      : grids_(grids),
        frame_(frame),
        band_bricks_(BricksPerBand(bricks, cam.height, kBandRows)),
        predict_(predict),
        width_(cam.width),
        height_(cam.height),
        bands_((cam.height + kBandRows - 1) / kBandRows),
        tile_rows_(std::max(1, (cam.height - 1 + kBandRows - 1) / kBandRows)),
        depth_(view->depth_m.ptr<float>(0)),  // a fresh cv::Mat: rows are contiguous
        shader_(cam, T_W_C, frame.voxel, view->depth_m, &view->shaded_bgr),
        row_hits_(cam.height, 0),
        task_work_(bands_ + (predict ? tile_rows_ : 0)) {
    PrepareBuffers();
  }

  // Pass 1 marches every ray of each band, then pass 2 shades every row.
  void RunMarched();
  // Bands and tile rows as one task graph (TaskGraph), each task run as soon as what it reads is
  // final: nothing waits for a whole pass.
  void RunPredicted();

  RaycastWork TotalWork() const;
  double HitFraction() const;

 private:
  void PrepareBuffers();
  // Runs body(caster, work) for task `task` on this thread's caster and books the caster's
  // trilinear samples and fetches to the task's work.
  template <typename Body>
  void Run(int task, const Body& body);
  // Band `band`: its depth bounds, then its tile corners' rays (every ray without prediction).
  void CastBand(int band, RayCaster& caster, RaycastWork& work);
  void MarchBandRays(int v0, int v1, RayCaster& caster, RaycastWork& work);
  // Tile row k: the rays between its corners, then the shading of its rows that are final. The
  // even tile rows shade their inner rows, the odd ones theirs with the shared edge rows.
  void FillTileRow(int k, RayCaster& caster, RaycastWork& work);
  // Pixel rows [v0, v1] of tile row k: neighbouring tile rows share their edge row.
  std::pair<int, int> TileSpan(int k) const;
  TaskGraph BuildTaskGraph() const;
  // Shades rows [v_begin, v_end).
  void ShadeRows(int v_begin, int v_end);

  const GridRefs& grids_;
  const RayFrame& frame_;
  // The bricks in view (the caller's, outliving this) per band of rows (BricksPerBand()).
  const std::vector<std::vector<const BrickInView*>> band_bricks_;
  const bool predict_;  // RaycastOptions::predict_from_neighbours
  const int width_, height_;
  const int bands_, tile_rows_;
  float* const depth_;
  const ViewShader shader_;
  BlockBounds bounds_{nullptr, 0};
  bool* known_ = nullptr;               // which pixels hold their result (prediction only)
  std::vector<int> corner_columns_;     // (prediction only)
  std::vector<size_t> row_hits_;        // pixels with a surface, per row
  std::vector<RaycastWork> task_work_;  // per task
  tbb::enumerable_thread_specific<std::unique_ptr<ThreadCaster>> casters_;
};

void ViewTasks::PrepareBuffers() {
  thread_local RaycastScratch buffers;
  const int blocks_per_row = (width_ + 1) / 2;
  buffers.bounds.resize(static_cast<size_t>(blocks_per_row) * ((height_ + 1) / 2));
  bounds_ = BlockBounds{buffers.bounds.data(), blocks_per_row};
  if (!predict_) return;
  const size_t pixels = static_cast<size_t>(width_) * height_;
  if (buffers.known_size < pixels) {
    buffers.known = std::make_unique<bool[]>(pixels);
    buffers.known_size = pixels;
  }
  known_ = buffers.known.get();
  for (int u = 0; u < width_; ++u) {
    if (IsCorner(u, width_)) corner_columns_.push_back(u);
  }
}

template <typename Body>
void ViewTasks::Run(int task, const Body& body) {
  std::unique_ptr<ThreadCaster>& mine = casters_.local();
  if (mine == nullptr) mine = std::make_unique<ThreadCaster>(grids_.tsdf, grids_.weight, frame_);
  RayCaster& caster = mine->caster;
  RaycastWork& work = task_work_[task];
  const uint64_t samples_before = caster.samples(), fetches_before = caster.fetches();
  body(caster, work);
  work.trilinear_samples += caster.samples() - samples_before;
  work.cell_fetches += caster.fetches() - fetches_before;
}

void ViewTasks::CastBand(int band, RayCaster& caster, RaycastWork& work) {
  const int v0 = band * kBandRows, v1 = std::min(height_, v0 + kBandRows);
  std::vector<float> scratch;
  const auto start = std::chrono::steady_clock::now();
  BandBounds(band_bricks_[band], v0, v1, width_, frame_.origin_i, frame_.ray_a, frame_.ray_du,
             frame_.ray_dv, bounds_, &scratch);
  work.bounds_ms +=
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  // Both images are cleared by the passes that write them, band by band in parallel.
  const size_t first = static_cast<size_t>(v0) * width_;
  const size_t count = static_cast<size_t>(v1 - v0) * width_;
  std::fill_n(depth_ + first, count, 0.0f);
  if (predict_) std::fill_n(known_ + first, count, false);
  MarchBandRays(v0, v1, caster, work);
}

void ViewTasks::MarchBandRays(int v0, int v1, RayCaster& caster, RaycastWork& work) {
  const int width = width_, height = height_;
  for (int v = v0; v < v1; ++v) {
    if (predict_ && !IsCorner(v, height)) continue;
    float* depth_row = depth_ + static_cast<size_t>(v) * width;
    for (int u = 0; u < width; ++u) {
      if (predict_ && !IsCorner(u, width)) continue;
      if (predict_) known_[static_cast<size_t>(v) * width + u] = true;
      const DepthInterval& b = bounds_.At(u, v);
      if (b.Empty()) continue;
      ++work.rays_marched;
      depth_row[u] = caster.Cast(u, v, b.near, b.far, &work);
    }
  }
}

std::pair<int, int> ViewTasks::TileSpan(int k) const {
  const int v0 = k * kBandRows;
  return {v0, std::min(height_ - 1, v0 + kBandRows)};
}

void ViewTasks::FillTileRow(int k, RayCaster& caster, RaycastWork& work) {
  const auto [v0, v1] = TileSpan(k);
  TileFiller<RayCaster> filler(caster, frame_, width_, bounds_, depth_, known_, &work);
  const std::vector<int>& columns = corner_columns_;
  for (size_t c = 0; c + 1 < std::max<size_t>(2, columns.size()); ++c) {
    filler.Fill(columns[c], v0, columns[std::min(c + 1, columns.size() - 1)], v1);
  }
  const bool own_edges = k % 2 == 1;
  ShadeRows(own_edges || v0 == 0 ? v0 : v0 + 1, own_edges || v1 == height_ - 1 ? v1 + 1 : v1);
}

TaskGraph ViewTasks::BuildTaskGraph() const {
  TaskGraph graph;
  const int tasks = bands_ + tile_rows_;
  graph.dependents.resize(tasks);
  graph.pending = std::make_unique<std::atomic<int>[]>(tasks);
  std::vector<int> before;  // the tasks tile row k waits for
  for (int k = 0; k < tile_rows_; ++k) {
    const auto [v0, v1] = TileSpan(k);
    before.clear();
    for (int band = v0 / kBandRows; band <= v1 / kBandRows; ++band) before.push_back(band);
    if (k % 2 == 1) {
      before.push_back(bands_ + k - 1);
      if (k + 1 < tile_rows_) before.push_back(bands_ + k + 1);
    }
    for (int task : before) graph.dependents[task].push_back(bands_ + k);
    graph.pending[bands_ + k].store(static_cast<int>(before.size()), std::memory_order_relaxed);
  }
  return graph;
}

void ViewTasks::RunMarched() {
  grids_.arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, bands_, 1), [&](const tbb::blocked_range<int>& r) {
      for (int band = r.begin(); band != r.end(); ++band) {
        Run(band, [&](RayCaster& caster, RaycastWork& work) { CastBand(band, caster, work); });
      }
    });
    tbb::parallel_for(
        tbb::blocked_range<int>(0, height_, 8),
        [&](const tbb::blocked_range<int>& rows) { ShadeRows(rows.begin(), rows.end()); });
  });
}

void ViewTasks::RunPredicted() {
  const TaskGraph graph = BuildTaskGraph();
  std::vector<int> first(bands_);  // the bands wait for nothing
  std::iota(first.begin(), first.end(), 0);
  grids_.arena.execute([&] {
    tbb::parallel_for_each(first.begin(), first.end(), [&](int task, tbb::feeder<int>& feeder) {
      Run(task, [&](RayCaster& caster, RaycastWork& work) {
        if (task < bands_) {
          CastBand(task, caster, work);
        } else {
          FillTileRow(task - bands_, caster, work);
        }
      });
      for (int next : graph.dependents[task]) {
        if (graph.pending[next].fetch_sub(1, std::memory_order_acq_rel) == 1) feeder.add(next);
      }
    });
  });
}

void ViewTasks::ShadeRows(int v_begin, int v_end) {
  ColourGrid::ConstAccessor colour_acc = grids_.colour.getConstAccessor();
  const auto colour_at = [&colour_acc](int x, int y, int z) {
    int32_t packed;
    if (!colour_acc.probeValue(openvdb::Coord(x, y, z), packed)) packed = kUncoloured;
    return Eigen::Vector3f(UnpackB(packed), UnpackG(packed), UnpackR(packed));
  };
  shader_.ShadeRows(v_begin, v_end, colour_at, row_hits_.data());
}

RaycastWork ViewTasks::TotalWork() const {
  RaycastWork total;
  for (const RaycastWork& w : task_work_) {
    total.rays_marched += w.rays_marched;
    total.rays_refined += w.rays_refined;
    total.rays_interpolated += w.rays_interpolated;
    total.march_steps += w.march_steps;
    total.trilinear_samples += w.trilinear_samples;
    total.cell_fetches += w.cell_fetches;
    total.bounds_ms += w.bounds_ms;
  }
  return total;
}

double ViewTasks::HitFraction() const {
  size_t hits = 0;
  for (size_t h : row_hits_) hits += h;
  return static_cast<double>(hits) / (static_cast<double>(width_) * height_);
}

}  // namespace
}  // namespace raycast

RenderedView TsdfMap::Raycast(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C_d,
                              const RaycastOptions& options) const {
  RenderedView view;
  // Both images are cleared by the tasks that write them.
  view.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1);
  view.shaded_bgr = cv::Mat(cam.height, cam.width, CV_8UC3);
  const Eigen::Isometry3f T_W_C = T_W_C_d.cast<float>();
  const raycast::RayFrame frame = raycast::MakeRayFrame(cam, T_W_C, options_, options);
  const raycast::GridRefs grids{*grids_->tsdf, *grids_->weight, *grids_->colour,
                                grids_->surface_bricks, *grids_->arena};
  const raycast::BoxProjector projector(cam, T_W_C.inverse(), frame.voxel, frame.near_clip,
                                        frame.far_clip);
  const std::vector<raycast::BrickInView> bricks =
      raycast::SurfaceBricksInView(grids.tsdf, grids.surface_bricks, projector, grids.arena);
  raycast::ViewTasks tasks(grids, cam, frame, T_W_C, bricks, options.predict_from_neighbours,
                           &view);
  if (options.predict_from_neighbours) {
    tasks.RunPredicted();
  } else {
    tasks.RunMarched();
  }
  view.work = tasks.TotalWork();
  view.hit_fraction = tasks.HitFraction();
  return view;
}

}  // namespace paintbrush::map
