// TsdfMap construction, fusion and point queries. Raycasting is in raycast/.
#include "server/map/tsdf_map.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <opencv2/imgproc.hpp>

#include "common/stage_timer.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

std::once_flag vdb_init_once;

Status RangeError(const char* field, double value, const char* range) {
  return {StatusCode::kInvalidArgument,
          std::string("map option ") + field + " = " + std::to_string(value) + " must be " + range};
}

// Near a depth discontinuity the projective distance (depth minus the voxel's depth) is far from
// the distance to the surface, and the 4 cm grid then ends convex edges early or grows them late:
// a voxel just beside a silhouette is a truncation away along its own ray (which sees the
// background) although the foreground edge is millimetres away, and a voxel just behind an edge
// (in its shadow) reads as inside although it may be free space seen from elsewhere. The rays of
// neighbouring pixels bound both: a voxel in free space is no farther from the surface than a
// surface point a neighbour observed, and a voxel behind the surface no farther than a free point
// on a neighbour's ray. Neighbours are read on two rings, a quarter and half a voxel's footprint
// away in 8 directions; only those across a jump of kJumpVoxels count (not the steady ramp of a
// surface seen at a grazing angle), so that on smooth surfaces the projective field (whose zero
// crossing is unbiased there) stays as it is.
constexpr float kJumpVoxels = 2.0f;
// Observations in the shadow of an edge are often wrong about the sign: they count this much.
constexpr float kShadowWeight = 0.3f;
// Near a surface seen at a grazing angle the projective distance is the distance along the ray,
// 1 / |cos| times the distance to the surface: a voxel 4 cm below a road seen 10 m away (at 9°)
// reads as 26 cm deep, beyond the truncation, and is never observed, so that rays rendering the
// road at a grazing angle find no inside behind its crossing (holes all over the far road and
// the walls along the street). Where the incidence |cos| between the surface normal and the
// ray is below kFullIncidence, distances are scaled by |cos| / kFullIncidence (at least
// kMinIncidence), towards the point-to-plane distance, and the band fused along the ray widens
// to match. Both sides scale alike, so the zero crossing of a plane stays where it is.
constexpr float kFullIncidence = 0.4f;
constexpr float kMinIncidence = 0.25f;

// Most voxels lie on smooth surfaces: neighbours are read only where the depth range of the
// square tile of the voxel's pixel and the eight tiles around it crosses a jump. The tiles come in
// a few sizes, and each voxel asks the smallest that still holds every neighbour it would read
// (whose rings shrink with depth): on noisy far readings a coarse tile nearly always spans a jump.
constexpr int kTileLevelPx[] = {2, 4, 16};
constexpr int kTileLevels = static_cast<int>(std::size(kTileLevelPx));
static_assert(kTileLevelPx[1] % kTileLevelPx[0] == 0 && kTileLevelPx[2] % kTileLevelPx[1] == 0);

// The least and greatest valid depth over each tile of one size and its eight neighbours.
struct DepthTiles {
  int px = 0, tiles_x = 0;
  std::vector<float> near, far;
};

struct DepthView {
  const cv::Mat& depth;
  float fx, fy, cx, cy, min_depth, max_depth;
  DepthTiles tiles[kTileLevels];

  // Per 2x2 pixel block: the scale of its distances, |cos| between the surface normal (from the
  // neighbouring depths) and the ray over kFullIncidence, in [kMinIncidence, 1]; 1 where the
  // neighbours do not continue one smooth surface. The caller's buffer, reused across frames.
  std::vector<float>& incidence;

  bool Valid(float d) const { return d >= min_depth && d <= max_depth; }

  // The distance scale at pixel (u, v): computed once per 2x2 block (at its top-left pixel).
  float Scale(int u, int v) const {
    return incidence[static_cast<size_t>(v >> 1) * ((depth.cols + 1) >> 1) + (u >> 1)];
  }

  // The smallest tiles whose 3x3 neighbourhood around pixel (u, v) holds every pixel within
  // `reach` of it (nullptr: none does).
  const DepthTiles* TilesFor(int reach) const {
    for (const DepthTiles& level : tiles) {
      if (reach <= level.px) return &level;
    }
    return nullptr;
  }

  // The valid depth range of every tile and its neighbours, at every tile size: the finest from
  // the pixels, each coarser one from the one before.
  void ComputeTiles(tbb::task_arena& arena) {
    std::vector<float> own_near, own_far;  // of the tiles themselves, at the last size
    int own_x = 0, own_px = 1;
    for (int level = 0; level < kTileLevels; ++level) {
      const int px = kTileLevelPx[level];
      if (level == 0) {
        OwnRangesFromPixels(arena, px, &own_near, &own_far);
      } else {
        Coarsen(px / own_px, own_x, &own_near, &own_far);
      }
      own_x = (depth.cols + px - 1) / px, own_px = px;
      SpreadToNeighbours(arena, px, own_near, own_far, &tiles[level]);
    }
  }

  // The valid depth range of each px-square tile.
  void OwnRangesFromPixels(tbb::task_arena& arena, int px, std::vector<float>* own_near,
                           std::vector<float>* own_far) const {
    const int tiles_x = (depth.cols + px - 1) / px, tiles_y = (depth.rows + px - 1) / px;
    own_near->assign(static_cast<size_t>(tiles_x) * tiles_y, std::numeric_limits<float>::max());
    own_far->assign(own_near->size(), 0.0f);
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<int>(0, tiles_y), [&](const tbb::blocked_range<int>& r) {
        for (int ty = r.begin(); ty != r.end(); ++ty) {
          float* lo = own_near->data() + static_cast<size_t>(ty) * tiles_x;
          float* hi = own_far->data() + static_cast<size_t>(ty) * tiles_x;
          for (int v = ty * px; v < std::min(depth.rows, (ty + 1) * px); ++v) {
            const float* row = depth.ptr<float>(v);
            for (int u = 0; u < depth.cols; ++u) {
              if (!Valid(row[u])) continue;
              lo[u / px] = std::min(lo[u / px], row[u]);
              hi[u / px] = std::max(hi[u / px], row[u]);
            }
          }
        }
      });
    });
  }

  // Tile ranges (own_x tiles a row) merged `factor` x `factor` into the next size's.
  void Coarsen(int factor, int own_x, std::vector<float>* own_near,
               std::vector<float>* own_far) const {
    const int own_y = static_cast<int>(own_near->size()) / own_x;
    const int tiles_x = (own_x + factor - 1) / factor, tiles_y = (own_y + factor - 1) / factor;
    std::vector<float> near_out(static_cast<size_t>(tiles_x) * tiles_y,
                                std::numeric_limits<float>::max());
    std::vector<float> far_out(near_out.size(), 0.0f);
    for (int y = 0; y < own_y; ++y) {
      for (int x = 0; x < own_x; ++x) {
        const size_t from = static_cast<size_t>(y) * own_x + x;
        const size_t to = static_cast<size_t>(y / factor) * tiles_x + x / factor;
        near_out[to] = std::min(near_out[to], (*own_near)[from]);
        far_out[to] = std::max(far_out[to], (*own_far)[from]);
      }
    }
    own_near->swap(near_out);
    own_far->swap(far_out);
  }

  // Each tile's range widened by its eight neighbours' (a row pass, then a column pass).
  void SpreadToNeighbours(tbb::task_arena& arena, int px, const std::vector<float>& own_near,
                          const std::vector<float>& own_far, DepthTiles* level) const {
    level->px = px;
    const int tiles_x = level->tiles_x = (depth.cols + px - 1) / px;
    const int tiles_y = (depth.rows + px - 1) / px;
    std::vector<float> row_near(own_near.size()), row_far(own_far.size());
    level->near.resize(own_near.size());
    level->far.resize(own_far.size());
    const auto index = [tiles_x](int x, int y) { return static_cast<size_t>(y) * tiles_x + x; };
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<int>(0, tiles_y), [&](const tbb::blocked_range<int>& r) {
        for (int y = r.begin(); y != r.end(); ++y) {
          for (int x = 0; x < tiles_x; ++x) {
            float lo = own_near[index(x, y)], hi = own_far[index(x, y)];
            if (x > 0) lo = std::min(lo, own_near[index(x - 1, y)]);
            if (x > 0) hi = std::max(hi, own_far[index(x - 1, y)]);
            if (x + 1 < tiles_x) lo = std::min(lo, own_near[index(x + 1, y)]);
            if (x + 1 < tiles_x) hi = std::max(hi, own_far[index(x + 1, y)]);
            row_near[index(x, y)] = lo, row_far[index(x, y)] = hi;
          }
        }
      });
      tbb::parallel_for(tbb::blocked_range<int>(0, tiles_y), [&](const tbb::blocked_range<int>& r) {
        for (int y = r.begin(); y != r.end(); ++y) {
          for (int x = 0; x < tiles_x; ++x) {
            float lo = row_near[index(x, y)], hi = row_far[index(x, y)];
            if (y > 0) lo = std::min(lo, row_near[index(x, y - 1)]);
            if (y > 0) hi = std::max(hi, row_far[index(x, y - 1)]);
            if (y + 1 < tiles_y) lo = std::min(lo, row_near[index(x, y + 1)]);
            if (y + 1 < tiles_y) hi = std::max(hi, row_far[index(x, y + 1)]);
            level->near[index(x, y)] = lo, level->far[index(x, y)] = hi;
          }
        }
      });
    });
  }

  // The distance scale of every 2x2 pixel block, from its top-left pixel and that pixel's four
  // neighbours. A neighbour pair continues the surface when the three inverse depths are affine
  // (within `jump` of depth), as a surface seen at a grazing angle is.
  void ComputeIncidence(tbb::task_arena& arena, float jump) {
    const int width = depth.cols, height = depth.rows;
    const int blocks_x = (width + 1) >> 1, blocks_y = (height + 1) >> 1;
    incidence.assign(static_cast<size_t>(blocks_x) * blocks_y, 1.0f);
    arena.execute([&] {
      tbb::parallel_for(
          tbb::blocked_range<int>(1, blocks_y), [&](const tbb::blocked_range<int>& r) {
            for (int by = r.begin(); by != r.end(); ++by) {
              const int v = 2 * by;
              if (v + 1 >= height) continue;
              const float* row = depth.ptr<float>(v);
              const float* up = depth.ptr<float>(v - 1);
              const float* down = depth.ptr<float>(v + 1);
              const float y = (v - cy) / fy, y_up = (v - 1 - cy) / fy, y_down = (v + 1 - cy) / fy;
              float* out = incidence.data() + static_cast<size_t>(by) * blocks_x;
              for (int bx = 1; 2 * bx + 1 < width; ++bx) {
                const int u = 2 * bx;
                const float d = row[u], dl = row[u - 1], dr = row[u + 1], du = up[u], dd = down[u];
                if (!Valid(d) || !Valid(dl) || !Valid(dr) || !Valid(du) || !Valid(dd)) continue;
                // Inverse depth is affine across a plane: its second difference, scaled to depth,
                // measures a jump.
                const float limit = jump / (d * d);
                const float w = 2.0f / d;
                if (!(std::abs(1.0f / dl + 1.0f / dr - w) < limit) ||
                    !(std::abs(1.0f / du + 1.0f / dd - w) < limit)) {
                  continue;
                }
                const float x = (u - cx) / fx, x_l = (u - 1 - cx) / fx, x_r = (u + 1 - cx) / fx;
                const Eigen::Vector3f tu(x_r * dr - x_l * dl, y * (dr - dl), dr - dl);
                const Eigen::Vector3f tv(x * (dd - du), y_down * dd - y_up * du, dd - du);
                const Eigen::Vector3f n = tu.cross(tv);
                const Eigen::Vector3f p(x * d, y * d, d);
                // |cos| = |n.p| / sqrt(norms); the square root only where it is under
                // kFullIncidence.
                const float norms = n.squaredNorm() * p.squaredNorm();
                const float dot = n.dot(p);
                if (!(norms > 0.0f) || dot * dot >= kFullIncidence * kFullIncidence * norms)
                  continue;
                out[bx] =
                    std::max(kMinIncidence, std::abs(dot) / (kFullIncidence * std::sqrt(norms)));
              }
            }
          });
    });
  }
};

// The projective sdf of a voxel at p_C (camera frame) whose pixel (u, v) sees depth d, bounded by
// the neighbouring rays as above; *shadow is set when a neighbour sees past a voxel behind the
// surface. The caller clamps the result to ±cap, so a voxel in free space at least cap in front
// of its reading (most of a band leaf's voxels) only reads neighbours that could bring it nearer:
// those seen within cap of its depth (a neighbour's point is no nearer to it than their depths
// differ).
inline float BoundByNeighbours(const DepthView& view, int u, int v, float d,
                               const Eigen::Vector3f& p_C, float sdf, float voxel, float cap,
                               bool* shadow) {
  static constexpr int kDu[8] = {1, -1, 0, 0, 1, 1, -1, -1};
  static constexpr int kDv[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  const float jump = kJumpVoxels * voxel;
  const bool inside = sdf < 0.0f;
  // A neighbour counts when it sees nearer than this pixel (free voxel) or past the voxel (inside),
  // and for a free voxel at least cap in front, nearer than cap from it.
  const bool capped = sdf >= cap;
  const float nearer_than = capped ? std::min(d - jump, p_C.z() + cap) : d - jump;
  const float farther_than = p_C.z() + jump;
  const float not_before = capped ? p_C.z() - cap : -1.0f;
  float bound = std::abs(sdf);
  const float quarter_px = 0.25f * view.fx * voxel / p_C.z();
  // The outer ring's radius in pixels, as the loop below rounds it.
  const int reach = std::max(1, static_cast<int>(quarter_px * 2 + 0.5f));
  if (const DepthTiles* tiles = view.TilesFor(reach); tiles != nullptr) {
    const int tile = (v / tiles->px) * tiles->tiles_x + u / tiles->px;
    if (inside ? !(tiles->far[tile] > farther_than) : !(tiles->near[tile] < nearer_than)) {
      return sdf;
    }
  }
  const int width = view.depth.cols, height = view.depth.rows;
  const auto depth_at = [&](int uu, int vv) {
    if (uu < 0 || vv < 0 || uu >= width || vv >= height) return 0.0f;
    const float dd = view.depth.ptr<float>(vv)[uu];
    return view.Valid(dd) ? dd : 0.0f;
  };
  int last_r = 0;
  for (int ring = 1; ring <= 2; ++ring) {
    const int r = std::max(1, static_cast<int>(quarter_px * ring + 0.5f));
    if (r == last_r) break;  // far away both rings round to the same pixels
    last_r = r;
    for (int dir = 0; dir < 8; ++dir) {
      const int un = u + kDu[dir] * r, vn = v + kDv[dir] * r;
      const float dn = depth_at(un, vn);
      if (dn == 0.0f) continue;
      if (inside ? !(dn > farther_than) : !(dn < nearer_than && dn > not_before)) continue;
      // A surface seen at a grazing angle changes depth fast but smoothly: its inverse depth is
      // affine across the pixel, so the neighbour on the other side continues the ramp. That is
      // no jump (the projective distance there is what fusion always stores).
      const float d_opposite = depth_at(u - kDu[dir] * r, v - kDv[dir] * r);
      if (d_opposite > 0.0f && std::abs(1.0f / dn - 2.0f / d + 1.0f / d_opposite) * d * d < jump) {
        continue;
      }
      const Eigen::Vector3f p_n((un - view.cx) / view.fx * dn, (vn - view.cy) / view.fy * dn, dn);
      if (inside) {
        // Nearest point of the free segment from the camera to p_n.
        const float t = std::clamp(p_C.dot(p_n) / p_n.squaredNorm(), 0.0f, 1.0f);
        bound = std::min(bound, (t * p_n - p_C).norm());
        *shadow = true;
      } else {
        bound = std::min(bound, (p_n - p_C).norm());
      }
    }
  }
  return inside ? -bound : bound;
}

// What fusing one frame reads, in the units and types of the loops: the map's options, the
// camera, the pose and the depth image (with its tiles and distance scales, once computed).
struct FrameFusion {
  FrameFusion(const TsdfMapOptions& options, const RgbdFrame& in, std::vector<float>& incidence)
      : frame(in),
        voxel(static_cast<float>(options.voxel_size_m)),
        inv_voxel(1.0f / voxel),
        trunc(static_cast<float>(options.truncation_m())),
        min_depth(static_cast<float>(options.min_depth_m)),
        max_depth(static_cast<float>(options.useful_depth_m())),
        max_weight(static_cast<float>(options.max_weight)),
        inv_dropoff(1.0f / std::max(trunc - voxel, 1e-6f)),
        sigma_per_m2(static_cast<float>(options.depth_sigma_per_m2)),
        full_weight_sigma(static_cast<float>(options.full_weight_sigma_m)),
        band_sigmas(static_cast<float>(options.band_sigmas)),
        fx(static_cast<float>(in.camera.fx)),
        fy(static_cast<float>(in.camera.fy)),
        cx(static_cast<float>(in.camera.cx)),
        cy(static_cast<float>(in.camera.cy)),
        T_W_C(in.T_W_C.cast<float>()),
        T_C_W(T_W_C.inverse()),
        has_colour(!in.colour_bgr.empty()),
        depth_view{in.depth_m, fx, fy, cx, cy, min_depth, max_depth, {}, incidence} {}

  const RgbdFrame& frame;
  const float voxel, inv_voxel, trunc, min_depth, max_depth, max_weight, inv_dropoff;
  const float sigma_per_m2, full_weight_sigma, band_sigmas;
  const float fx, fy, cx, cy;
  const Eigen::Isometry3f T_W_C, T_C_W;
  const bool has_colour;
  DepthView depth_view;

  // How much a reading at depth d counts and how far behind it the band reaches, from its
  // uncertainty σz = sigma_per_m2 · d²: inverse variance beyond full_weight_sigma, and
  // band_sigmas · σz (between one and two truncations).
  struct Reading {
    float weight, band;
  };
  Reading ReadingAt(float d) const {
    if (sigma_per_m2 == 0.0f) return {1.0f, trunc};
    const float sigma = sigma_per_m2 * d * d;
    const float ratio = full_weight_sigma / sigma;
    return {ratio >= 1.0f ? 1.0f : ratio * ratio,
            std::clamp(band_sigmas * sigma, trunc, 2 * trunc)};
  }
};

// 1. The leaves that the truncation band crosses, sorted and unique: a truncation either side of
// each reading, divided by the pixel's distance scale (wider along rays that meet a surface at a
// grazing angle). Samples the band of every `stride`-th pixel at steps of at most half a leaf; a
// pixel's footprint at 20 m with stride 4 is still under half a leaf.
std::vector<uint64_t> BandLeafKeys(const FrameFusion& f, tbb::task_arena& arena) {
  constexpr int kStride = 4;
  const PinholeCamera& cam = f.frame.camera;
  const float leaf_m = f.voxel * kLeafDim;
  std::vector<std::vector<uint64_t>> row_keys((cam.height + kStride - 1) / kStride);
  arena.execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<int>(0, static_cast<int>(row_keys.size())),
        [&](const tbb::blocked_range<int>& rows) {
          for (int r = rows.begin(); r != rows.end(); ++r) {
            const int v = r * kStride;
            const float* depth_row = f.frame.depth_m.ptr<float>(v);
            std::vector<uint64_t>& keys = row_keys[r];
            uint64_t last_key = ~0ull;
            for (int u = 0; u < cam.width; u += kStride) {
              const float d = depth_row[u];
              if (!f.depth_view.Valid(d)) continue;
              const Eigen::Vector3f ray_C((u - f.cx) / f.fx, (v - f.cy) / f.fy, 1.0f);
              const float half_band = f.ReadingAt(d).band / f.depth_view.Scale(u, v);
              const int band_samples =
                  static_cast<int>(std::ceil(2.0f * half_band / (0.5f * leaf_m))) + 1;
              const float band_step = 2.0f * half_band / static_cast<float>(band_samples - 1);
              for (int s = 0; s < band_samples; ++s) {
                const float z = std::max(f.min_depth, d - half_band + s * band_step);
                const Eigen::Vector3f p = (f.T_W_C * (ray_C * z)) * f.inv_voxel;
                const openvdb::Coord origin(static_cast<int>(std::floor(p.x() + 0.5f)) & ~7,
                                            static_cast<int>(std::floor(p.y() + 0.5f)) & ~7,
                                            static_cast<int>(std::floor(p.z() + 0.5f)) & ~7);
                const uint64_t key = LeafKey(origin);
                if (key != last_key) keys.push_back(key);
                last_key = key;
              }
            }
            std::sort(keys.begin(), keys.end());
            keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
          }
        });
  });
  std::vector<uint64_t> keys;
  for (const auto& row : row_keys) keys.insert(keys.end(), row.begin(), row.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

// 1b. Free-space carving: the leaves holding surface (entries of `surface_bricks`) that lie in
// front of the readings, where this frame sees through to something farther. Their voxels are
// then fused like the band's: a voxel in front of a reading by more than a truncation is set
// towards free space, so that surface left by a moving object (or a stray fragment) fades as
// soon as the space it occupies is seen through. Samples every kCarveStride-th pixel's ray at
// half-leaf steps, from the nearest fused depth to the start of the reading's band.
std::vector<uint64_t> CarvedLeafKeys(const FrameFusion& f,
                                     const std::unordered_map<uint64_t, SurfaceBricks>& surface,
                                     tbb::task_arena& arena) {
  constexpr int kCarveStride = 8;
  const PinholeCamera& cam = f.frame.camera;
  const float step = 0.5f * f.voxel * kLeafDim;
  std::vector<std::vector<uint64_t>> row_keys((cam.height + kCarveStride - 1) / kCarveStride);
  if (surface.empty()) return {};
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, static_cast<int>(row_keys.size())),
                      [&](const tbb::blocked_range<int>& rows) {
                        for (int r = rows.begin(); r != rows.end(); ++r) {
                          const int v = r * kCarveStride;
                          const float* depth_row = f.frame.depth_m.ptr<float>(v);
                          uint64_t last_key = ~0ull;
                          for (int u = 0; u < cam.width; u += kCarveStride) {
                            const float d = depth_row[u];
                            if (!f.depth_view.Valid(d)) continue;
                            const Eigen::Vector3f ray_C((u - f.cx) / f.fx, (v - f.cy) / f.fy, 1.0f);
                            const float end = d - f.ReadingAt(d).band / f.depth_view.Scale(u, v);
                            for (float z = f.min_depth; z < end; z += step) {
                              const Eigen::Vector3f p = (f.T_W_C * (ray_C * z)) * f.inv_voxel;
                              const uint64_t key = LeafKey(
                                  openvdb::Coord(static_cast<int>(std::floor(p.x() + 0.5f)) & ~7,
                                                 static_cast<int>(std::floor(p.y() + 0.5f)) & ~7,
                                                 static_cast<int>(std::floor(p.z() + 0.5f)) & ~7));
                              if (key != last_key && surface.count(key) != 0) {
                                row_keys[r].push_back(key);
                              }
                              last_key = key;
                            }
                          }
                        }
                      });
  });
  std::vector<uint64_t> keys;
  for (const auto& row : row_keys) keys.insert(keys.end(), row.begin(), row.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

// One leaf in each of the three grids.
struct LeafSet {
  TsdfLeaf* tsdf;
  WeightLeaf* weight;
  ColourLeaf* colour;
};

// 2. The leaves of `keys`, created where missing (counted in *allocated) and appended to
// *leaves. Topology changes happen here, on one thread, in all three grids alike.
void TouchLeaves(std::span<const uint64_t> keys, TsdfGrid& tsdf, WeightGrid& weight,
                 ColourGrid& colour, std::vector<LeafSet>* leaves, size_t* allocated) {
  TsdfGrid::Accessor tsdf_acc = tsdf.getAccessor();
  WeightGrid::Accessor weight_acc = weight.getAccessor();
  ColourGrid::Accessor colour_acc = colour.getAccessor();
  for (uint64_t key : keys) {
    const openvdb::Coord origin = LeafOriginFromKey(key);
    TsdfLeaf* tsdf_leaf = tsdf_acc.probeLeaf(origin);
    if (tsdf_leaf == nullptr) {
      tsdf_leaf = tsdf_acc.touchLeaf(origin);
      ++*allocated;
    }
    leaves->push_back({tsdf_leaf, weight_acc.touchLeaf(origin), colour_acc.touchLeaf(origin)});
  }
}

// The voxel buffers of one leaf set, fetched once per leaf.
struct LeafBuffers {
  TsdfLeaf& tsdf_leaf;
  WeightLeaf& weight_leaf;
  ColourLeaf& colour_leaf;
  const float* tsdf;
  const WeightValue* weight;
  const int32_t* colour;
};

// The projective update of the voxel at `offset` (p_C in the camera frame) from the pixel it
// projects to; false where the frame says nothing about it.
inline bool FuseVoxel(const FrameFusion& f, const Eigen::Vector3f& p_C, int offset,
                      const LeafBuffers& leaf) {
  if (p_C.z() < f.min_depth) return false;
  const PinholeCamera& cam = f.frame.camera;
  const float inv_z = 1.0f / p_C.z();
  const int u = static_cast<int>(f.fx * p_C.x() * inv_z + f.cx + 0.5f);
  const int v = static_cast<int>(f.fy * p_C.y() * inv_z + f.cy + 0.5f);
  if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) return false;
  const float d = f.frame.depth_m.ptr<float>(v)[u];
  if (!f.depth_view.Valid(d)) return false;
  const float sdf = (d - p_C.z()) * f.depth_view.Scale(u, v);
  const FrameFusion::Reading reading = f.ReadingAt(d);
  if (sdf < -reading.band) return false;
  // Observations behind the surface count less the deeper they are (as voxblox's weight
  // drop-off): a voxel behind an edge from one view is often free space seen from another, and
  // full weight there grows ghost surfaces beside silhouettes. The drop-off spans the reading's
  // band, and the whole observation counts as much as the reading's uncertainty allows.
  float w_obs = sdf >= -f.voxel ? 1.0f
                : reading.band == f.trunc
                    ? (f.trunc + sdf) * f.inv_dropoff
                    : (reading.band + sdf) / std::max(reading.band - f.voxel, 1e-6f);
  if (w_obs <= 0.0f) return false;
  w_obs *= reading.weight;
  float distance = sdf;
  if (std::abs(sdf) > 0.5f * f.voxel) {
    bool shadow = false;
    distance = BoundByNeighbours(f.depth_view, u, v, d, p_C, sdf, f.voxel, f.trunc, &shadow);
    if (shadow) w_obs *= kShadowWeight;
  }
  const float tsdf = std::clamp(distance, -f.trunc, f.trunc);
  const float w = leaf.weight[offset];
  const float w_new = w + w_obs;
  leaf.tsdf_leaf.setValueOn(offset, (leaf.tsdf[offset] * w + tsdf * w_obs) / w_new);
  leaf.weight_leaf.setValueOn(offset, std::min(w_new, f.max_weight));
  if (f.has_colour && sdf < f.trunc) {
    const cv::Vec3b bgr = f.frame.colour_bgr.ptr<cv::Vec3b>(v)[u];
    const int32_t old = leaf.colour[offset];
    const auto blend = [&](int before, int seen) {
      return static_cast<int>((before * w + seen * w_obs) / w_new + 0.5f);
    };
    leaf.colour_leaf.setValueOn(offset,
                                PackBgr(blend(UnpackB(old), bgr[0]), blend(UnpackG(old), bgr[1]),
                                        blend(UnpackR(old), bgr[2])));
  }
  return true;
}

// 3. The projective update of every voxel of one leaf, walked along z in the camera frame;
// returns how many were updated.
uint32_t IntegrateLeaf(const FrameFusion& f, const LeafSet& set) {
  const LeafBuffers leaf{*set.tsdf,
                         *set.weight,
                         *set.colour,
                         set.tsdf->buffer().data(),
                         set.weight->buffer().data(),
                         set.colour->buffer().data()};
  const Eigen::Vector3f step_z = f.T_C_W.linear().col(2) * f.voxel;
  const openvdb::Coord origin = set.tsdf->origin();
  uint32_t count = 0;
  for (int x = 0; x < kLeafDim; ++x) {
    for (int y = 0; y < kLeafDim; ++y) {
      const Eigen::Vector3f p_W((origin.x() + x) * f.voxel, (origin.y() + y) * f.voxel,
                                origin.z() * f.voxel);
      Eigen::Vector3f p_C = f.T_C_W * p_W;
      for (int z = 0; z < kLeafDim; ++z, p_C += step_z) {
        count += FuseVoxel(f, p_C, (x << 6) | (y << 3) | z, leaf);
      }
    }
  }
  return count;
}

}  // namespace

// 4. The surface bricks of a leaf (declared in vdb_grids.h: paging recomputes them too).
SurfaceBricks SurfaceBricksOf(const TsdfLeaf& leaf, float surface_band) {
  int lo[8][3], hi[8][3];
  for (int b = 0; b < 8; ++b)
    lo[b][0] = lo[b][1] = lo[b][2] = 3, hi[b][0] = hi[b][1] = hi[b][2] = 0;
  SurfaceBricks surface;
  for (auto it = leaf.cbeginValueOn(); it; ++it) {
    if (!(std::abs(*it) < surface_band)) continue;
    const int pos = static_cast<int>(it.pos());
    const int b = BrickBit(pos);
    const int local[3] = {(pos >> 6) & 3, (pos >> 3) & 3, pos & 3};
    surface.mask |= 1 << b;
    for (int a = 0; a < 3; ++a) {
      lo[b][a] = std::min(lo[b][a], local[a]);
      hi[b][a] = std::max(hi[b][a], local[a]);
    }
  }
  for (int b = 0; b < 8; ++b) {
    for (int a = 0; a < 3; ++a) {
      surface.box[b] =
          static_cast<uint16_t>(surface.box[b] | (lo[b][a] << (2 * a)) | (hi[b][a] << (2 * a + 6)));
    }
  }
  return surface;
}

Status TsdfMapOptions::Validate() const {
  if (!(voxel_size_m >= 0.001 && voxel_size_m <= 1.0))
    return RangeError("voxel_size_m", voxel_size_m, "in [0.001, 1]");
  if (!(truncation_voxels >= 1.0 && truncation_voxels <= 16.0))
    return RangeError("truncation_voxels", truncation_voxels, "in [1, 16]");
  if (!(min_depth_m >= 0.0 && min_depth_m < max_depth_m))
    return RangeError("min_depth_m", min_depth_m, "non-negative and below max_depth_m");
  if (!(max_depth_m > 0.0 && max_depth_m <= 200.0))
    return RangeError("max_depth_m", max_depth_m, "in (0, 200]");
  if (!(max_weight >= 1.0 && max_weight <= 1e6))
    return RangeError("max_weight", max_weight, "in [1, 1e6]");
  if (num_threads < 0 || num_threads > 256)
    return RangeError("num_threads", num_threads, "in [0, 256]");
  if (!(depth_sigma_per_m2 >= 0.0 && depth_sigma_per_m2 <= 1.0))
    return RangeError("depth_sigma_per_m2", depth_sigma_per_m2, "in [0, 1]");
  if (!(full_weight_sigma_m > 0.0 && full_weight_sigma_m <= 10.0))
    return RangeError("full_weight_sigma_m", full_weight_sigma_m, "in (0, 10]");
  if (!(band_sigmas >= 0.0 && band_sigmas <= 10.0))
    return RangeError("band_sigmas", band_sigmas, "in [0, 10]");
  if (!(max_depth_sigma_m > 0.0 && max_depth_sigma_m <= 100.0))
    return RangeError("max_depth_sigma_m", max_depth_sigma_m, "in (0, 100]");
  if (!(max_resident_mib >= 0.0 && max_resident_mib <= 1e7))
    return RangeError("max_resident_mib", max_resident_mib, "in [0, 1e7]");
  if (max_fusion_pixels < 0 || max_fusion_pixels > (int64_t{1} << 40))
    return RangeError("max_fusion_pixels", static_cast<double>(max_fusion_pixels), "in [0, 2^40]");
  return Status::Ok();
}

double TsdfMapOptions::useful_depth_m() const {
  if (depth_sigma_per_m2 <= 0.0) return max_depth_m;
  return std::min(max_depth_m, std::sqrt(max_depth_sigma_m / depth_sigma_per_m2));
}

TsdfMap::TsdfMap(const TsdfMapOptions& options) : options_(options), grids_(new Grids) {
  std::call_once(vdb_init_once, [] {
    openvdb::initialize();
    if (!WeightGrid::isRegistered()) WeightGrid::registerGrid();  // for page files
  });
  const auto transform = openvdb::math::Transform::createLinearTransform(options_.voxel_size_m);
  grids_->tsdf = TsdfGrid::create(static_cast<float>(options_.truncation_m()));
  grids_->tsdf->setName("tsdf");
  grids_->tsdf->setGridClass(openvdb::GRID_LEVEL_SET);
  grids_->weight = WeightGrid::create(WeightValue(0.0f));
  grids_->weight->setName("weight");
  grids_->colour = ColourGrid::create(0);
  grids_->colour->setName("colour_rgb");
  for (openvdb::GridBase* grid : std::initializer_list<openvdb::GridBase*>{
           grids_->tsdf.get(), grids_->weight.get(), grids_->colour.get()}) {
    grid->setTransform(transform);
  }
  const int threads = options_.num_threads > 0
                          ? options_.num_threads
                          : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  grids_->arena = std::make_unique<tbb::task_arena>(threads);
}

TsdfMap::~TsdfMap() = default;

namespace {

// `frame` at the fusion resolution when it has more than max_pixels pixels (max_pixels > 0):
// the nearest depth reading of each new pixel (no depths mixed across an edge), colour averaged,
// the intrinsics scaled with the image.
std::optional<RgbdFrame> AtFusionResolution(const RgbdFrame& frame, int64_t max_pixels) {
  const double pixels = static_cast<double>(frame.camera.width) * frame.camera.height;
  if (max_pixels <= 0 || pixels <= static_cast<double>(max_pixels)) return std::nullopt;
  const double scale = std::sqrt(static_cast<double>(max_pixels) / pixels);
  const cv::Size size(std::max(1, static_cast<int>(frame.camera.width * scale)),
                      std::max(1, static_cast<int>(frame.camera.height * scale)));
  RgbdFrame out;
  out.frame_index = frame.frame_index;
  out.stamp_ns = frame.stamp_ns;
  out.camera = frame.camera.Resized(size.width, size.height);
  out.T_W_C = frame.T_W_C;
  cv::resize(frame.depth_m, out.depth_m, size, 0, 0, cv::INTER_NEAREST_EXACT);
  if (!frame.colour_bgr.empty()) {
    cv::resize(frame.colour_bgr, out.colour_bgr, size, 0, 0, cv::INTER_AREA);
  }
  return out;
}

}  // namespace

// One frame's fusion in progress: what PlanFusion found and how far the slices got.
struct FusionJob {
  FusionJob(const TsdfMapOptions& options, const RgbdFrame& frame, std::vector<float>& incidence)
      : reduced(AtFusionResolution(frame, options.max_fusion_pixels)),
        fusion(options, reduced ? *reduced : frame, incidence) {}
  std::optional<RgbdFrame> reduced;  // the frame at the fusion resolution, when it is larger
  FrameFusion fusion;
  std::vector<uint64_t> keys;  // the band's and the carved leaves, sorted
  bool prepared = false;       // refused blocks dropped from keys, paged ones brought back
  size_t allocated = 0;        // keys[0, allocated) have their leaves in `leaves`
  std::vector<LeafSet> leaves;
  size_t integrated = 0;  // leaves[0, integrated) are fused
  FusionSummary summary;
};

void FusionJobDeleter::operator()(FusionJob* job) const { delete job; }

FusionSummary TsdfMap::Fuse(const RgbdFrame& frame) {
  FusionJobPtr job = PlanFusion(frame);
  while (!AllocateSlice(job.get(), 0)) {
  }
  while (!IntegrateSlice(job.get(), 0)) {
  }
  return FinishFusion(job.get());
}

FusionJobPtr TsdfMap::PlanFusion(const RgbdFrame& frame) const {
  Stopwatch watch;
  // The depth image's tiles and distance scales (timed with the allocation). The scales' buffer
  // is kept across calls, as the thread's: a fresh one costs a page fault per 4 KiB. So the
  // job's steps run on the thread that planned it.
  thread_local std::vector<float> incidence;
  FusionJobPtr job(new FusionJob(options_, frame, incidence));
  FrameFusion& fusion = job->fusion;
  fusion.depth_view.ComputeTiles(*grids_->arena);
  fusion.depth_view.ComputeIncidence(*grids_->arena, kJumpVoxels * fusion.voxel);

  job->keys = BandLeafKeys(fusion, *grids_->arena);
  if (options_.carve_free_space) {
    const std::vector<uint64_t> carved =
        CarvedLeafKeys(fusion, grids_->surface_bricks, *grids_->arena);
    std::vector<uint64_t> merged;
    merged.reserve(job->keys.size() + carved.size());
    std::set_union(job->keys.begin(), job->keys.end(), carved.begin(), carved.end(),
                   std::back_inserter(merged));
    job->keys.swap(merged);
  }
  job->summary.allocate_ms = watch.ElapsedMs();
  return job;
}

bool TsdfMap::AllocateSlice(FusionJob* job, double budget_ms) {
  Stopwatch watch;
  if (!job->prepared) {
    PrepareFusionLeaves(&job->keys);
    job->leaves.reserve(job->keys.size());
    job->prepared = true;
  }
  while (job->allocated < job->keys.size()) {
    const size_t end = budget_ms > 0 ? std::min(job->keys.size(), job->allocated + kAllocateChunk)
                                     : job->keys.size();
    const std::span<const uint64_t> chunk(job->keys.data() + job->allocated, end - job->allocated);
    TouchLeaves(chunk, *grids_->tsdf, *grids_->weight, *grids_->colour, &job->leaves,
                &job->summary.leaves_allocated);
    job->allocated = end;
    if (budget_ms > 0 && watch.ElapsedMs() >= budget_ms) break;
  }
  job->summary.allocate_ms += watch.ElapsedMs();
  return job->allocated == job->keys.size();
}

bool TsdfMap::IntegrateSlice(FusionJob* job, double budget_ms) {
  Stopwatch watch;
  // Leaves are fused in chunks between clock reads, both cores on each chunk; chunks grow within
  // a slice (a small first one keeps a slice near its budget, larger ones cost less overhead).
  size_t chunk = 64;
  const std::vector<LeafSet>& leaves = job->leaves;
  while (job->integrated < leaves.size()) {
    const size_t begin = job->integrated;
    const size_t end = budget_ms > 0 ? std::min(leaves.size(), begin + chunk) : leaves.size();
    chunk = std::min<size_t>(2 * chunk, 256);
    // Leaves are disjoint, so the updates run in parallel without races.
    std::vector<uint32_t> updated(end - begin, 0);
    std::vector<SurfaceBricks> bricks(end - begin);
    grids_->arena->execute([&] {
      tbb::parallel_for(
          tbb::blocked_range<size_t>(begin, end, 8), [&](const tbb::blocked_range<size_t>& range) {
            for (size_t i = range.begin(); i != range.end(); ++i) {
              updated[i - begin] = IntegrateLeaf(job->fusion, leaves[i]);
              if (updated[i - begin] != 0) {
                bricks[i - begin] = SurfaceBricksOf(*leaves[i].tsdf, 0.5f * job->fusion.trunc);
              }
            }
          });
    });
    // 5. The changed leaves: dirty for meshing and streaming, and their surface bricks.
    for (size_t i = begin; i < end; ++i) {
      if (updated[i - begin] == 0) continue;
      job->summary.voxels_updated += updated[i - begin];
      const uint64_t key = LeafKey(leaves[i].tsdf->origin());
      grids_->dirty_leaves.insert(key);
      if (bricks[i - begin].mask != 0) {
        grids_->surface_bricks[key] = bricks[i - begin];
      } else {
        grids_->surface_bricks.erase(key);
      }
    }
    job->integrated = end;
    if (budget_ms > 0 && watch.ElapsedMs() >= budget_ms) break;
  }
  job->summary.integrate_ms += watch.ElapsedMs();
  return job->integrated == leaves.size();
}

FusionSummary TsdfMap::FinishFusion(FusionJob* job) {
  job->summary.leaves_touched = job->leaves.size();
  ++grids_->frames_fused;
  return job->summary;
}

std::optional<float> TsdfMap::InterpolateSdf(const Eigen::Vector3d& p_W) const {
  const Eigen::Vector3d p = p_W / options_.voxel_size_m;
  const Eigen::Vector3d base = p.array().floor();
  const Eigen::Vector3d f = p - base;
  const openvdb::Coord b(static_cast<int>(base.x()), static_cast<int>(base.y()),
                         static_cast<int>(base.z()));
  TsdfGrid::ConstAccessor acc = grids_->tsdf->getConstAccessor();
  double value = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const int dx = corner & 1, dy = (corner >> 1) & 1, dz = (corner >> 2) & 1;
    float sdf;
    if (!acc.probeValue(b.offsetBy(dx, dy, dz), sdf)) return std::nullopt;
    value += sdf * (dx ? f.x() : 1 - f.x()) * (dy ? f.y() : 1 - f.y()) * (dz ? f.z() : 1 - f.z());
  }
  return static_cast<float>(value);
}

namespace {
openvdb::Coord NearestVoxel(const Eigen::Vector3d& p_W, double voxel) {
  return openvdb::Coord(static_cast<int>(std::floor(p_W.x() / voxel + 0.5)),
                        static_cast<int>(std::floor(p_W.y() / voxel + 0.5)),
                        static_cast<int>(std::floor(p_W.z() / voxel + 0.5)));
}
}  // namespace

float TsdfMap::WeightAt(const Eigen::Vector3d& p_W) const {
  return grids_->weight->getConstAccessor().getValue(NearestVoxel(p_W, options_.voxel_size_m));
}

std::optional<Eigen::Vector3i> TsdfMap::ColourAt(const Eigen::Vector3d& p_W) const {
  int32_t packed;
  if (!grids_->colour->getConstAccessor().probeValue(NearestVoxel(p_W, options_.voxel_size_m),
                                                     packed)) {
    return std::nullopt;
  }
  return Eigen::Vector3i(UnpackB(packed), UnpackG(packed), UnpackR(packed));
}

std::vector<Eigen::Vector3i> TsdfMap::TakeDirtyLeaves() {
  std::vector<Eigen::Vector3i> origins;
  origins.reserve(grids_->dirty_leaves.size());
  for (uint64_t key : grids_->dirty_leaves) {
    const openvdb::Coord o = LeafOriginFromKey(key);
    origins.emplace_back(o.x(), o.y(), o.z());
  }
  grids_->dirty_leaves.clear();
  return origins;
}

size_t TsdfMap::DirtyLeafCount() const { return grids_->dirty_leaves.size(); }

uint64_t TsdfMap::FramesFused() const { return grids_->frames_fused; }

bool TsdfMap::HasPagedBlocks() const { return !grids_->pages.paged.empty(); }

MapStats TsdfMap::Stats() const {
  MapStats stats;
  stats.frames_fused = grids_->frames_fused;
  stats.active_voxels = grids_->tsdf->tree().activeVoxelCount();
  stats.leaf_nodes = grids_->tsdf->tree().leafCount();
  stats.memory_bytes =
      grids_->tsdf->memUsage() + grids_->weight->memUsage() + grids_->colour->memUsage();
  return stats;
}

MapMemory TsdfMap::MemoryBreakdown() const {
  MapMemory memory;
  memory.tsdf = GridMemoryOf(*grids_->tsdf);
  memory.weight = GridMemoryOf(*grids_->weight);
  memory.colour = GridMemoryOf(*grids_->colour);
  memory.labels = LabelMemory();
  memory.surface_leaves = grids_->surface_bricks.size();
  const float free_at = 0.999f * static_cast<float>(options_.truncation_m());
  WeightGrid::ConstAccessor weight_acc = grids_->weight->getConstAccessor();
  for (auto leaf = grids_->tsdf->tree().cbeginLeaf(); leaf; ++leaf) {
    memory.allocated_voxels += TsdfLeaf::SIZE;
    const WeightLeaf* weight = weight_acc.probeConstLeaf(leaf->origin());
    uint64_t active = 0;
    bool all_free = true;
    for (auto it = leaf->cbeginValueOn(); it; ++it) {
      ++active;
      all_free = all_free && *it >= free_at;
      if (weight != nullptr && weight->getValue(it.pos()) < 1.0f) ++memory.low_weight_voxels;
    }
    memory.active_voxels += active;
    if (active == 0) ++memory.empty_leaves;
    if (active != 0 && all_free) ++memory.free_leaves;
  }
  return memory;
}

}  // namespace paintbrush::map
