#include "server/semantics/mean_field.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <type_traits>
#include <unordered_map>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace paintbrush::semantics {
namespace {

// Classes one update handles on the stack.
constexpr int kMaxClasses = 1024;
// Kernel values below this are dropped from the graph (they cannot move a marginal).
constexpr float kMinKernel = 1e-4f;
// Log-unary of the padding entries of a row: exp() of it is 0.
constexpr float kPadding = -1e4f;

// exp(x) to ~2e-5 relative, branch-free so that loops over a row vectorise: 2^(x log2 e) as
// 2^integer (the exponent bits) times a degree-6 polynomial for 2^fraction.
inline float FastExp(float x) {
  x = std::min(std::max(x, -87.0f), 88.0f);
  const float t = x * 1.442695041f;
  const float integer = std::floor(t);
  const float f = t - integer;
  float p = 1.540353e-4f;
  p = p * f + 1.333355e-3f;
  p = p * f + 9.618129e-3f;
  p = p * f + 5.550411e-2f;
  p = p * f + 2.402265e-1f;
  p = p * f + 6.931472e-1f;
  p = p * f + 1.0f;
  return std::bit_cast<float>(std::bit_cast<int32_t>(p) + (static_cast<int32_t>(integer) << 23));
}

// One mean-field update of rows [begin, end) with rows of S floats (S = 0: `stride` at run time).
// With S fixed the accumulators are small local arrays the compiler keeps in vector registers;
// two of them (even and odd edges) halve the chain of dependent multiply-adds.
template <int S>
void UpdateRows(size_t begin, size_t end, size_t stride, int k, const ClassId* fixed,
                const uint32_t* offsets, const uint32_t* neighbours, const float* weights,
                const float* log_unaries, const float* q, float* next_q) {
  constexpr size_t kWidth = S > 0 ? static_cast<size_t>(S) : kMaxClasses;
  const size_t width = S > 0 ? static_cast<size_t>(S) : stride;
  alignas(64) float a0[kWidth];
  alignas(64) float a1[kWidth];
  for (size_t i = begin; i != end; ++i) {
    float* out = next_q + i * width;
    if (fixed[i] != kNoClass) {
      std::copy_n(q + i * width, width, out);
      continue;
    }
    for (size_t c = 0; c < width; ++c) {
      a0[c] = log_unaries[i * width + c];
      a1[c] = 0;
    }
    uint32_t e = offsets[i];
    const uint32_t e_end = offsets[i + 1];
    for (; e + 1 < e_end; e += 2) {
      const float w0 = weights[e], w1 = weights[e + 1];
      const float* q0 = q + static_cast<size_t>(neighbours[e]) * width;
      const float* q1 = q + static_cast<size_t>(neighbours[e + 1]) * width;
      for (size_t c = 0; c < width; ++c) {
        a0[c] += w0 * q0[c];
        a1[c] += w1 * q1[c];
      }
    }
    if (e < e_end) {
      const float w0 = weights[e];
      const float* q0 = q + static_cast<size_t>(neighbours[e]) * width;
      for (size_t c = 0; c < width; ++c) a0[c] += w0 * q0[c];
    }
    for (size_t c = 0; c < width; ++c) a0[c] += a1[c];
    float top = a0[0];
    for (int c = 1; c < k; ++c) top = std::max(top, a0[c]);
    float sum = 0;
    for (size_t c = 0; c < width; ++c) {
      a0[c] = FastExp(a0[c] - top);
      sum += a0[c];
    }
    const float scale = 1.0f / sum;
    for (size_t c = 0; c < width; ++c) out[c] = static_cast<int>(c) < k ? a0[c] * scale : 0.0f;
  }
}

uint64_t CellCode(int64_t x, int64_t y, int64_t z) {
  constexpr int64_t kOffset = 1 << 20;  // cells of ≥ 1 cm: ±10 km
  return (static_cast<uint64_t>(x + kOffset) & 0x1FFFFF) |
         (static_cast<uint64_t>(y + kOffset) & 0x1FFFFF) << 21 |
         (static_cast<uint64_t>(z + kOffset) & 0x1FFFFF) << 42;
}

// Voxels sorted by the cell (a cube of edge `size`) that holds them, and each cell's range in
// that order: the spatial hash that finds each voxel's neighbours within one cell's edge.
struct CellGrid {
  struct Cell {
    uint32_t begin, end;  // range in `sorted`
  };
  float size = 0;
  std::vector<std::pair<uint64_t, uint32_t>> sorted;  // (cell code, voxel), by cell code
  std::vector<Cell> cells;
  std::unordered_map<uint64_t, uint32_t> index;  // cell code → index in `cells`

  Eigen::Vector3i CellOf(const Eigen::Vector3f& x) const {
    return Eigen::Vector3i(static_cast<int>(std::floor(x.x() / size)),
                           static_cast<int>(std::floor(x.y() / size)),
                           static_cast<int>(std::floor(x.z() / size)));
  }
  // The occupied cells among the 27 around and including `c`, into `near`; returns how many.
  int CellsAround(const Eigen::Vector3i& c, std::array<Cell, 27>* near) const {
    int count = 0;
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const auto it = index.find(CellCode(c.x() + dx, c.y() + dy, c.z() + dz));
          if (it != index.end()) (*near)[count++] = cells[it->second];
        }
      }
    }
    return count;
  }
};

CellGrid BuildCellGrid(const std::vector<Eigen::Vector3f>& p, float cell) {
  const size_t n = p.size();
  CellGrid grid;
  grid.size = cell;
  grid.sorted.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3i c = grid.CellOf(p[i]);
    grid.sorted[i] = {CellCode(c.x(), c.y(), c.z()), static_cast<uint32_t>(i)};
  }
  std::sort(grid.sorted.begin(), grid.sorted.end());
  grid.index.reserve(n / 4 + 1);
  for (size_t b = 0; b < n;) {
    size_t e = b + 1;
    while (e < n && grid.sorted[e].first == grid.sorted[b].first) ++e;
    grid.index.emplace(grid.sorted[b].first, static_cast<uint32_t>(grid.cells.size()));
    grid.cells.push_back({static_cast<uint32_t>(b), static_cast<uint32_t>(e)});
    b = e;
  }
  return grid;
}

// A voxel as the kernels see it. The appearance kernel's exponent is the squared distance between
// scaled 9-vectors (position, colour, normal), so one pass over a pair computes it.
struct alignas(16) KernelPoint {
  float x[3];  // position (m), for the radius and the smoothness kernel
  float f[9];  // scaled position, colour, normal
};

// The kernel points of the problem's voxels in `sorted` order, so that a cell's are contiguous.
std::vector<KernelPoint> KernelPoints(const MeanFieldProblem& problem,
                                      const std::vector<std::pair<uint64_t, uint32_t>>& sorted,
                                      const MeanFieldOptions& options) {
  const float sp = std::sqrt(1.0f / (2 * options.position_sigma_m * options.position_sigma_m));
  const float sc = std::sqrt(1.0f / (2 * options.colour_sigma * options.colour_sigma));
  const float sn = std::sqrt(1.0f / (2 * options.normal_sigma * options.normal_sigma));
  const std::vector<Eigen::Vector3f>& p = problem.positions_W;
  std::vector<KernelPoint> points(sorted.size());
  for (size_t s = 0; s < sorted.size(); ++s) {
    const uint32_t i = sorted[s].second;
    KernelPoint& q = points[s];
    for (int a = 0; a < 3; ++a) {
      q.x[a] = p[i][a];
      q.f[a] = sp * p[i][a];
      q.f[3 + a] = sc * problem.colours[i][a];
      q.f[6 + a] = sn * problem.normals_W[i][a];
    }
  }
  return points;
}

// The pairwise weight of two voxels: the appearance kernel plus the smoothness kernel (when on),
// within the radius.
struct PairKernel {
  explicit PairKernel(const MeanFieldOptions& o)
      : r2(o.radius_m * o.radius_m),
        inv_s(1.0f / (2 * o.smoothness_sigma_m * o.smoothness_sigma_m)),
        appearance(o.appearance_weight),
        smoothness(o.smoothness_weight),
        smooth(smoothness > 0) {}

  // False when the voxels are farther apart than the radius.
  bool Weight(const KernelPoint& a, const KernelPoint& b, float* weight) const {
    const float ex = a.x[0] - b.x[0], ey = a.x[1] - b.x[1], ez = a.x[2] - b.x[2];
    const float d2 = ex * ex + ey * ey + ez * ez;
    if (d2 > r2) return false;
    float e = 0;
    for (int m = 0; m < 9; ++m) {
      const float d = a.f[m] - b.f[m];
      e += d * d;
    }
    float w = appearance * FastExp(-e);
    if (smooth) w += smoothness * FastExp(-d2 * inv_s);
    *weight = w;
    return true;
  }

  const float r2, inv_s, appearance, smoothness;
  const bool smooth;
};

// Each voxel's edges (neighbour, weight), in per-chunk lists filled in `sorted` order.
struct EdgeLists {
  struct Chunk {
    std::vector<uint32_t> neighbours;
    std::vector<float> weights;
  };
  std::vector<Chunk> chunks;
  std::vector<uint32_t> counts;      // per voxel (original index)
  std::vector<uint64_t> first_edge;  // per voxel: where its edges start in its chunk
  std::vector<uint32_t> chunk_of;    // per voxel
};

// Parallel over cells: each looks up its 27 neighbour cells once and pairs its voxels with
// theirs, keeping the pairs whose kernel is not negligible.
EdgeLists FindEdges(const CellGrid& grid, const std::vector<KernelPoint>& points,
                    const PairKernel& kernel, const std::vector<Eigen::Vector3f>& p) {
  const size_t n = points.size();
  EdgeLists edges;
  edges.counts.assign(n, 0);
  edges.first_edge.assign(n, 0);
  edges.chunk_of.assign(n, 0);
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(64, grid.cells.size() / 64));
  edges.chunks.resize(chunks);
  tbb::parallel_for(size_t{0}, chunks, [&](size_t chunk) {
    EdgeLists::Chunk& part = edges.chunks[chunk];
    const size_t begin = grid.cells.size() * chunk / chunks;
    const size_t end = grid.cells.size() * (chunk + 1) / chunks;
    std::array<CellGrid::Cell, 27> near;
    for (size_t ci = begin; ci < end; ++ci) {
      const CellGrid::Cell& own = grid.cells[ci];
      const int near_count = grid.CellsAround(grid.CellOf(p[grid.sorted[own.begin].second]), &near);
      for (uint32_t s = own.begin; s < own.end; ++s) {
        const uint32_t i = grid.sorted[s].second;
        edges.first_edge[i] = part.neighbours.size();
        edges.chunk_of[i] = static_cast<uint32_t>(chunk);
        uint32_t count = 0;
        for (int k = 0; k < near_count; ++k) {
          for (uint32_t t = near[k].begin; t < near[k].end; ++t) {
            float w;
            if (t == s || !kernel.Weight(points[s], points[t], &w) || w < kMinKernel) continue;
            part.neighbours.push_back(grid.sorted[t].second);
            part.weights.push_back(w);
            ++count;
          }
        }
        edges.counts[i] = count;
      }
    }
  });
  return edges;
}

// The edges in CSR form, in voxel order.
void PackEdges(const EdgeLists& edges, std::vector<uint32_t>* offsets,
               std::vector<uint32_t>* neighbours, std::vector<float>* weights) {
  const size_t n = edges.counts.size();
  offsets->assign(n + 1, 0);
  size_t total = 0;
  for (size_t i = 0; i < n; ++i) {
    (*offsets)[i] = static_cast<uint32_t>(total);
    total += edges.counts[i];
  }
  (*offsets)[n] = static_cast<uint32_t>(total);
  neighbours->resize(total);
  weights->resize(total);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 4096), [&](const auto& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) {
      const EdgeLists::Chunk& part = edges.chunks[edges.chunk_of[i]];
      std::copy_n(part.neighbours.data() + edges.first_edge[i], edges.counts[i],
                  neighbours->data() + (*offsets)[i]);
      std::copy_n(part.weights.data() + edges.first_edge[i], edges.counts[i],
                  weights->data() + (*offsets)[i]);
    }
  });
}

// The class a posterior row prefers: the first of its maxima (0 for a flat row, "no idea").
int PreferredClass(const float* posterior, int num_classes) {
  return static_cast<int>(std::max_element(posterior, posterior + num_classes) - posterior);
}

}  // namespace

Status Validate(const MeanFieldOptions& o) {
  const auto bad = [](const char* field) {
    return Status(StatusCode::kInvalidArgument,
                  std::string("MeanFieldOptions.") + field + " must be > 0");
  };
  if (!(o.radius_m >= 0.01f)) return bad("radius_m (≥ 0.01)");
  if (!(o.appearance_weight >= 0)) return bad("appearance_weight");
  if (!(o.position_sigma_m > 0)) return bad("position_sigma_m");
  if (!(o.colour_sigma > 0)) return bad("colour_sigma");
  if (!(o.normal_sigma > 0)) return bad("normal_sigma");
  if (!(o.smoothness_weight >= 0)) return bad("smoothness_weight");
  if (!(o.smoothness_sigma_m > 0)) return bad("smoothness_sigma_m");
  if (!(o.min_probability > 0 && o.min_probability < 1)) return bad("min_probability (< 1)");
  return Status::Ok();
}

MeanFieldCrf::MeanFieldCrf(const MeanFieldOptions& options) : options_(options) {}

Status MeanFieldCrf::SetProblem(MeanFieldProblem problem) {
  const size_t n = problem.keys.size();
  const int k = problem.num_classes;
  if (k < 1 || k > kMaxClasses) {
    return {StatusCode::kInvalidArgument, "mean-field: num_classes must be in [1, 1024]"};
  }
  if (problem.positions_W.size() != n || problem.colours.size() != n ||
      problem.normals_W.size() != n || problem.fixed_labels.size() != n ||
      problem.unaries.size() != n * static_cast<size_t>(k)) {
    return {StatusCode::kInvalidArgument, "mean-field: problem arrays differ in length"};
  }
  if (!problem.classes.empty() &&
      (problem.classes.size() != static_cast<size_t>(k) || problem.classes[0] != kNoClass)) {
    return {StatusCode::kInvalidArgument,
            "mean-field: classes must name every column, kNoClass first"};
  }
  for (const ClassId label : problem.fixed_labels) {
    if (label >= k) {
      return {StatusCode::kInvalidArgument,
              "mean-field: fixed label " + std::to_string(label) + " ≥ num_classes"};
    }
  }
  // Warm start: the last marginals of the voxels this problem shares with the previous one,
  // unless the voxel's evidence changed its mind (its unary now prefers another class, e.g. the
  // surface was repainted): a stale marginal would spend the iterations undoing itself.
  std::vector<float> previous_q = std::move(q_);
  const std::vector<float> previous_unaries = std::move(problem_.unaries);
  std::unordered_map<VoxelKey, uint32_t, VoxelKeyHash> previous_index;
  if (problem_.num_classes == k && problem_.classes == problem.classes) {
    previous_index.reserve(problem_.keys.size());
    for (size_t i = 0; i < problem_.keys.size(); ++i) {
      previous_index.emplace(problem_.keys[i], static_cast<uint32_t>(i));
    }
  }
  const size_t previous_stride = stride_;
  problem_ = std::move(problem);
  stride_ = (static_cast<size_t>(k) + 7) / 8 * 8;
  log_unaries_.assign(n * stride_, kPadding);
  q_.assign(n * stride_, 0.0f);
  next_q_.assign(n * stride_, 0.0f);
  warm_started_ = 0;
  for (size_t i = 0; i < n; ++i) {
    SetUnary(i, &problem_.unaries[i * k]);
    float* q = &q_[i * stride_];
    const auto it = previous_index.find(problem_.keys[i]);
    if (it != previous_index.end() &&
        PreferredClass(&previous_unaries[static_cast<size_t>(it->second) * k], k) ==
            PreferredClass(&problem_.unaries[i * k], k)) {
      std::copy_n(&previous_q[static_cast<size_t>(it->second) * previous_stride], k, q);
      ++warm_started_;
    } else {
      float sum = 0;
      for (int c = 0; c < k; ++c) sum += q[c] = std::exp(log_unaries_[i * stride_ + c]);
      for (int c = 0; c < k; ++c) q[c] /= sum;
    }
    ResetFixed(i);
  }
  BuildNeighbours();
  return Status::Ok();
}

void MeanFieldCrf::SetUnary(size_t voxel, const float* posterior) {
  if (voxel >= size()) return;
  const int k = problem_.num_classes;
  float* unary = &problem_.unaries[voxel * k];
  float* log_unary = &log_unaries_[voxel * stride_];
  for (int c = 0; c < k; ++c) {
    unary[c] = posterior[c];
    log_unary[c] = std::log(std::max(posterior[c], options_.min_probability));
  }
}

void MeanFieldCrf::ResetFixed(size_t voxel) {
  const ClassId label = problem_.fixed_labels[voxel];
  if (label == kNoClass) return;
  std::fill_n(&q_[voxel * stride_], stride_, 0.0f);
  q_[voxel * stride_ + label] = 1.0f;
}

void MeanFieldCrf::SetFixedLabel(size_t voxel, ClassId label) {
  if (voxel >= size() || label >= problem_.num_classes) return;
  problem_.fixed_labels[voxel] = label;
  ResetFixed(voxel);
}

void MeanFieldCrf::BuildNeighbours() {
  const CellGrid grid = BuildCellGrid(problem_.positions_W, options_.radius_m);
  const std::vector<KernelPoint> points = KernelPoints(problem_, grid.sorted, options_);
  const EdgeLists edges = FindEdges(grid, points, PairKernel(options_), problem_.positions_W);
  PackEdges(edges, &offsets_, &neighbours_, &weights_);
}

void MeanFieldCrf::Iterate(int iterations) {
  const size_t n = size();
  const int k = problem_.num_classes;
  for (int iteration = 0; iteration < iterations; ++iteration) {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024), [&](const auto& range) {
      const auto run = [&](auto width) {
        UpdateRows<decltype(width)::value>(
            range.begin(), range.end(), stride_, k, problem_.fixed_labels.data(), offsets_.data(),
            neighbours_.data(), weights_.data(), log_unaries_.data(), q_.data(), next_q_.data());
      };
      if (stride_ == 8) {
        run(std::integral_constant<int, 8>{});
      } else if (stride_ == 16) {
        run(std::integral_constant<int, 16>{});
      } else {
        run(std::integral_constant<int, 0>{});
      }
    });
    q_.swap(next_q_);
  }
}

std::vector<float> MeanFieldCrf::Marginals() const {
  const int k = problem_.num_classes;
  std::vector<float> out(size() * k);
  for (size_t i = 0; i < size(); ++i) std::copy_n(&q_[i * stride_], k, &out[i * k]);
  return out;
}

std::vector<ClassId> MeanFieldCrf::Labels() const {
  const int k = problem_.num_classes;
  std::vector<ClassId> labels(size());
  for (size_t i = 0; i < labels.size(); ++i) {
    const float* q = &q_[i * stride_];
    labels[i] = static_cast<ClassId>(std::max_element(q, q + k) - q);
  }
  return labels;
}

}  // namespace paintbrush::semantics
