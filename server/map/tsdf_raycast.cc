// TsdfMap::Raycast: renders the zero crossing of the TSDF from a camera pose.
//
// Tasks over bands of rows, run on both cores as soon as the rows they read are final. (1) Per
// band: the surface bricks in view (4^3 voxels that hold the surface, kept per leaf by Fuse) are
// intersected with the band's rays (a slab test per 2x2 pixel block over the brick's projected
// rectangle, the box widened to hold the block's four rays), giving every ray a depth interval
// that holds its first to its last surface brick. The rays of a grid of tile corners (every 8th
// pixel) then march that interval in index space: through space without a leaf they jump to the
// leaf's exit, in the band they step by the stored distance, and the positive-to-negative
// crossing is placed on the trilinear field (Newton steps inside a bracket, else the Illinois
// method; corner values of a cell are read once and reused). (2) Per row of tiles, once the bands
// it spans are done: the other rays. A tile whose corners lie on one smooth surface predicts its
// rays' crossings, each then found on the field from there or, in flat tiles, interpolated
// (TileFiller); other tiles are split down to marched rays (but for edge midpoints between two
// agreeing corners in front of the other two or two pixels apart). Then (3) the shading of its
// final rows, a row at a time on vector lanes: normals from the depth image, colour from the
// nearest voxel, looked up once per run of pixels in one voxel.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <utility>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_for_each.h>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

constexpr int kBandRows = 8;  // rows per unit of parallel work
constexpr float kFar = std::numeric_limits<float>::max();
// The grey of surface voxels without a colour.
const int32_t kUncoloured = PackBgr(170, 170, 170);

// The depth interval [near, far] that holds the surface bricks a ray meets (near > far: none).
struct DepthInterval {
  float near, far;
  bool Empty() const { return near > far; }
};

// The depth intervals of an image's rays, one per block of 2x2 pixels (it holds those of all
// four rays).
struct BlockBounds {
  DepthInterval* blocks;
  int blocks_per_row;
  const DepthInterval& At(int u, int v) const {
    return blocks[static_cast<size_t>(v >> 1) * blocks_per_row + (u >> 1)];
  }
};

// Buffers of one Raycast() call (all of them written before they are read).
struct RaycastScratch {
  std::vector<DepthInterval> bounds;  // per 2x2 block of pixels
  // Whether the depth image holds the pixel's result: bools, not bytes, whose stores the compiler
  // must assume alias every member and local the filler reads.
  std::unique_ptr<bool[]> known;
  size_t known_size = 0;
};

// A surface brick in view: its voxel box in index space and the pixels it can cover.
struct BrickInView {
  Eigen::Vector3f lo, hi;  // box [min - 0.5, max + 0.5] in voxel index units
  int u0, v0, u1, v1;      // inclusive pixel rectangle, clipped to the image
  // How far (index units) the ray of any point of a pixel strays from the ray of its 2x2 block's
  // centre while inside the box.
  float pad;
};

// Projects world boxes into the image; conservative (a box partly behind the camera covers all).
class BoxProjector {
 public:
  BoxProjector(const PinholeCamera& cam, const Eigen::Isometry3f& T_C_W, float voxel,
               float near_clip, float far_clip)
      : cam_(cam),
        T_C_W_(T_C_W),
        voxel_(voxel),
        near_clip_(near_clip),
        far_clip_(far_clip),
        half_pixel_spread_(
            0.5f *
            static_cast<float>(std::sqrt(1.0 / (cam.fx * cam.fx) + 1.0 / (cam.fy * cam.fy))) /
            voxel) {}

  // Pixel rectangle of the index box [lo, hi]; false when the box is certainly out of view.
  // `z_far`, when given, receives the box's greatest depth.
  bool Project(const Eigen::Vector3f& lo_i, const Eigen::Vector3f& hi_i, int* u0, int* v0, int* u1,
               int* v1, float* z_far = nullptr) const {
    const Eigen::Vector3f lo = lo_i * voxel_, hi = hi_i * voxel_;
    float zmin = kFar, zmax = -kFar;
    float umin = kFar, umax = -kFar, vmin = kFar, vmax = -kFar;
    bool behind = false;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3f p_W(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(),
                                c & 4 ? hi.z() : lo.z());
      const Eigen::Vector3f p = T_C_W_ * p_W;
      zmin = std::min(zmin, p.z());
      zmax = std::max(zmax, p.z());
      if (p.z() < near_clip_) {
        behind = true;
        continue;
      }
      const float inv_z = 1.0f / p.z();
      const float u = cam_.fx * p.x() * inv_z + cam_.cx, v = cam_.fy * p.y() * inv_z + cam_.cy;
      umin = std::min(umin, u), umax = std::max(umax, u);
      vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    }
    if (zmax < near_clip_ || zmin > far_clip_) return false;
    if (z_far != nullptr) *z_far = zmax;
    if (behind) {
      umin = vmin = 0;
      umax = cam_.width, vmax = cam_.height;
    }
    if (umax < 0 || vmax < 0 || umin >= cam_.width || vmin >= cam_.height) return false;
    // Pixel centres are at integer (u, v); widen by one so rounding never loses a covered ray.
    *u0 = std::max(0, static_cast<int>(std::floor(umin)) - 1);
    *v0 = std::max(0, static_cast<int>(std::floor(vmin)) - 1);
    *u1 = std::min(cam_.width - 1, static_cast<int>(std::ceil(umax)) + 1);
    *v1 = std::min(cam_.height - 1, static_cast<int>(std::ceil(vmax)) + 1);
    return true;
  }

  // How far apart (index units) at depth z the rays of two points of one 2x2 pixel block can be
  // at most from its centre's: half a pixel along each image axis.
  float BlockPad(float z) const { return z * half_pixel_spread_; }

  bool Visible(const openvdb::CoordBBox& box) const {
    int u0, v0, u1, v1;
    return Project(Eigen::Vector3f(box.min().x(), box.min().y(), box.min().z()).array() - 0.5f,
                   Eigen::Vector3f(box.max().x(), box.max().y(), box.max().z()).array() + 0.5f, &u0,
                   &v0, &u1, &v1);
  }

 private:
  const PinholeCamera& cam_;
  const Eigen::Isometry3f T_C_W_;
  const float voxel_, near_clip_, far_clip_;
  // Index units per unit of depth that rays half a pixel apart along both image axes diverge by.
  const float half_pixel_spread_;
};

// Mixes three coordinates into 32 bits whose top bits index a small direct-mapped cache.
inline uint32_t MixCoords(uint32_t x, uint32_t y, uint32_t z) {
  return x * 0x9E3779B1u ^ y * 0x85EBCA77u ^ z * 0xC2B2AE3Du;
}

inline int Offset(int x, int y, int z) { return ((x & 7) << 6) | ((y & 7) << 3) | (z & 7); }
// The surface bricks of the grid that the camera can see, gathered in parallel over the visible
// internal nodes of 128^3 voxels (in tree order, whatever the threads).
std::vector<BrickInView> SurfaceBricksInView(
    const TsdfGrid& grid, const std::unordered_map<uint64_t, SurfaceBricks>& surface_bricks,
    const BoxProjector& projector, tbb::task_arena& arena) {
  using Node1 = TsdfGrid::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  std::vector<const Node1*> nodes;
  for (auto it2 = grid.tree().root().cbeginChildOn(); it2; ++it2) {
    if (!projector.Visible(it2->getNodeBoundingBox())) continue;
    for (auto it1 = it2->cbeginChildOn(); it1; ++it1) {
      if (projector.Visible(it1->getNodeBoundingBox())) nodes.push_back(&*it1);
    }
  }
  std::vector<std::vector<BrickInView>> per_node(nodes.size());
  arena.execute([&] {
    tbb::parallel_for(size_t{0}, nodes.size(), [&](size_t n) {
      std::vector<BrickInView>& bricks = per_node[n];
      for (auto leaf = nodes[n]->cbeginChildOn(); leaf; ++leaf) {
        const auto found = surface_bricks.find(LeafKey(leaf->origin()));
        if (found == surface_bricks.end()) continue;
        const SurfaceBricks& surface = found->second;
        for (int bit = 0; bit < 8; ++bit) {
          if (!(surface.mask & (1 << bit))) continue;
          const openvdb::Coord lo = leaf->origin().offsetBy(
              (bit >> 2 & 1) * kBrickDim, (bit >> 1 & 1) * kBrickDim, (bit & 1) * kBrickDim);
          BrickInView brick;
          for (int a = 0; a < 3; ++a) {
            brick.lo[a] = static_cast<float>(lo[a] + surface.Lo(bit, a)) - 0.5f;
            brick.hi[a] = static_cast<float>(lo[a] + surface.Hi(bit, a)) + 0.5f;
          }
          float z_far;
          if (projector.Project(brick.lo, brick.hi, &brick.u0, &brick.v0, &brick.u1, &brick.v1,
                                &z_far)) {
            brick.pad = projector.BlockPad(z_far);
            bricks.push_back(brick);
          }
        }
      }
    });
  });
  size_t total = 0;
  for (const auto& bricks : per_node) total += bricks.size();
  std::vector<BrickInView> bricks;
  bricks.reserve(total);
  for (const auto& node_bricks : per_node) {
    bricks.insert(bricks.end(), node_bricks.begin(), node_bricks.end());
  }
  return bricks;
}

// Leaves by voxel coordinate through a small direct-mapped cache in front of the accessor: rays of
// a band revisit the same few hundred leaves, and a hit costs a hash and a compare. Absent leaves
// are cached too. NOT thread safe (one per thread).
class LeafCache {
 public:
  struct Entry {
    uint64_t key = ~0ull;
    const TsdfLeaf* leaf = nullptr;
    const float* data = nullptr;
    // Whether voxel `offset` of this (present) leaf is observed.
    bool IsOn(int offset) const {
      return (leaf->getValueMask().getWord<uint64_t>(offset >> 6) >> (offset & 63)) & 1;
    }
  };

  explicit LeafCache(const TsdfGrid::ConstAccessor& acc) : acc_(acc) {}

  [[gnu::always_inline]] Entry Get(int x, int y, int z) {
    const uint32_t lx = static_cast<uint32_t>(x >> 3), ly = static_cast<uint32_t>(y >> 3),
                   lz = static_cast<uint32_t>(z >> 3);
    const uint64_t key = (static_cast<uint64_t>(lx & 0x1fffff) << 42) |
                         (static_cast<uint64_t>(ly & 0x1fffff) << 21) | (lz & 0x1fffff);
    Entry& e = entries_[MixCoords(lx, ly, lz) >> (32 - kLog2Size)];
    if (e.key != key) {
      e.key = key;
      e.leaf = acc_.probeConstLeaf(openvdb::Coord(x, y, z));
      e.data = e.leaf != nullptr ? e.leaf->buffer().data() : nullptr;
    }
    return e;
  }

 private:
  static constexpr int kLog2Size = 9;
  const TsdfGrid::ConstAccessor& acc_;
  Entry entries_[1 << kLog2Size];
};

// The eight TSDF values of recently sampled trilinear cells, read once and reused by every sample
// in them (the refinement of a crossing alternates between the cells of its bracket ends, and
// the crossings of neighbouring rays lie in the same few cells). NOT thread safe (one per thread).
class TrilinearCells {
 public:
  explicit TrilinearCells(LeafCache& leaves) : leaves_(leaves) {}

  // Share of a sample's trilinear weight that must be observed for it to count.
  static constexpr float kMinObserved = 0.5f;

  // Trilinear TSDF at index-space point p; false when less than kMinObserved of it is observed.
  bool Sample(const Eigen::Vector3f& p, float* out) {
    const float bx = std::floor(p.x()), by = std::floor(p.y()), bz = std::floor(p.z());
    const Cell* cell = CellAt(static_cast<int>(bx), static_cast<int>(by), static_cast<int>(bz));
    if (!cell->ok) return false;
    const float* v = cell->v;
    const float fx = p.x() - bx, fy = p.y() - by, fz = p.z() - bz;
    if (cell->on != 0xff) {
      // Some corners unobserved: interpolate over the observed ones, renormalised, when they
      // carry at least half of the trilinear weight (the unobserved corners' values are 0, and
      // `observed` is the trilinear weight of the observed ones).
      const float weight = Trilinear(cell->observed, fx, fy, fz);
      if (weight < kMinObserved) return false;
      *out = Trilinear(v, fx, fy, fz) / weight;
      return true;
    }
    *out = Trilinear(v, fx, fy, fz);
    return true;
  }

  // Trilinear TSDF and its gradient at p as Sample() interpolates it: over the observed corners,
  // renormalised, where some are not; false when less than min_observed of it is observed.
  bool SampleObservedWithGradient(const Eigen::Vector3f& p, float* out, Eigen::Vector3f* gradient,
                                  float min_observed = kMinObserved) {
    const float bx = std::floor(p.x()), by = std::floor(p.y()), bz = std::floor(p.z());
    const Cell* cell = CellAt(static_cast<int>(bx), static_cast<int>(by), static_cast<int>(bz));
    if (!cell->ok) return false;
    const float* v = cell->v;
    const float fx = p.x() - bx, fy = p.y() - by, fz = p.z() - bz;
    if (cell->on == 0xff) return Full(v, fx, fy, fz, out, gradient);
    // f = S / W with S the trilinear interpolation of the values (0 where unobserved) and W that
    // of the observed corners' weights: grad f = (grad S - f grad W) / W.
    float sum, weight;
    Eigen::Vector3f d_sum, d_weight;
    Full(cell->observed, fx, fy, fz, &weight, &d_weight);
    if (weight < min_observed) return false;
    Full(v, fx, fy, fz, &sum, &d_sum);
    const float inv_weight = 1.0f / weight;
    *out = sum * inv_weight;
    *gradient = (d_sum - *out * d_weight) * inv_weight;
    return true;
  }

  uint64_t samples() const { return samples_; }
  uint64_t fetches() const { return fetches_; }

 private:
  // Trilinear interpolation of corner values v at fractions (fx, fy, fz).
  static float Trilinear(const float* v, float fx, float fy, float fz) {
    const float x00 = v[0] + fx * (v[1] - v[0]), x10 = v[2] + fx * (v[3] - v[2]);
    const float x01 = v[4] + fx * (v[5] - v[4]), x11 = v[6] + fx * (v[7] - v[6]);
    const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
    return y0 + fz * (y1 - y0);
  }

  // Trilinear interpolation of corner values v and its gradient at fractions (fx, fy, fz).
  static bool Full(const float* v, float fx, float fy, float fz, float* out,
                   Eigen::Vector3f* gradient) {
    const float dx00 = v[1] - v[0], dx10 = v[3] - v[2], dx01 = v[5] - v[4], dx11 = v[7] - v[6];
    const float x00 = v[0] + fx * dx00, x10 = v[2] + fx * dx10;
    const float x01 = v[4] + fx * dx01, x11 = v[6] + fx * dx11;
    const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
    *out = y0 + fz * (y1 - y0);
    const float gx0 = dx00 + fy * (dx10 - dx00), gx1 = dx01 + fy * (dx11 - dx01);
    (*gradient)[0] = gx0 + fz * (gx1 - gx0);
    (*gradient)[1] = (x10 - x00) + fz * ((x11 - x01) - (x10 - x00));
    (*gradient)[2] = y1 - y0;
    return true;
  }

  struct Cell {
    int x = std::numeric_limits<int>::max(), y = 0, z = 0;
    bool ok = false;
    uint8_t on = 0;  // bit c: corner c observed
    // Corner (x + (c & 1), y + (c >> 1 & 1), z + (c >> 2 & 1)) at c: its TSDF (0 where not
    // observed) and, where some corner is not, whether it is observed (1 or 0).
    float v[8];
    float observed[8];
    bool Is(int cx, int cy, int cz) const { return cx == x && cy == y && cz == z; }
  };

  // The cell with lowest corner (x, y, z), kept or read now.
  const Cell* CellAt(int x, int y, int z) {
    ++samples_;
    // Direct-mapped by the cell's coordinates: neighbouring rays' crossings revisit a few cells.
    Cell* cell = &cells_[MixCoords(x, y, z) >> (32 - kLog2Cells)];
    if (!cell->Is(x, y, z)) {
      cell->x = x, cell->y = y, cell->z = z;
      cell->ok = Fetch(x, y, z, cell->v, &cell->on);
      if (cell->on != 0xff) {
        for (int c = 0; c < 8; ++c) {
          const bool on = (cell->on >> c) & 1;
          cell->observed[c] = on ? 1.0f : 0.0f;
          cell->v[c] = on ? cell->v[c] : 0.0f;
        }
      }
    }
    return cell;
  }

  // The cell's corner values and which are observed; false when none is.
  bool Fetch(int x, int y, int z, float* v, uint8_t* on) {
    ++fetches_;
    const bool cross_x = (x & 7) == 7, cross_y = (y & 7) == 7, cross_z = (z & 7) == 7;
    if (!(cross_x | cross_y | cross_z)) {
      // All eight corners in one leaf: read its buffer directly.
      const LeafCache::Entry e = leaves_.Get(x, y, z);
      if (e.leaf == nullptr) return false;
      // The value mask holds 64 bits per x-slab (bit y*8 + z): the 2x2 corners of both slabs.
      const auto& mask = e.leaf->getValueMask();
      const int shift = ((y & 7) << 3) | (z & 7);
      const uint64_t lo = mask.getWord<uint64_t>(x & 7) >> shift;
      const uint64_t hi = mask.getWord<uint64_t>((x & 7) + 1) >> shift;
      // Corner bits: c = dx | dy << 1 | dz << 2; slab bits 0: (y, z), 1: (y, z+1), 8: (y+1, z), 9.
      *on = static_cast<uint8_t>((lo & 1) | (hi & 1) << 1 | (lo >> 8 & 1) << 2 |
                                 (hi >> 8 & 1) << 3 | (lo >> 1 & 1) << 4 | (hi >> 1 & 1) << 5 |
                                 (lo >> 9 & 1) << 6 | (hi >> 9 & 1) << 7);
      const float* data = e.data;
      const int o = Offset(x, y, z);
      v[0] = data[o], v[1] = data[o + 64], v[2] = data[o + 8], v[3] = data[o + 72];
      v[4] = data[o + 1], v[5] = data[o + 65], v[6] = data[o + 9], v[7] = data[o + 73];
      return *on != 0;
    }
    // The cell straddles leaves: look each distinct leaf up once. Corner c lies in the leaf of
    // corner k, where k keeps the bits of c whose axis crosses a leaf face (k <= c).
    LeafCache::Entry leaf_of[8];
    const int crossing = (cross_x ? 1 : 0) | (cross_y ? 2 : 0) | (cross_z ? 4 : 0);
    *on = 0;
    for (int c = 0; c < 8; ++c) {
      const int cx = x + (c & 1), cy = y + ((c >> 1) & 1), cz = z + ((c >> 2) & 1);
      const int k = c & crossing;
      leaf_of[c] = k == c ? leaves_.Get(cx, cy, cz) : leaf_of[k];
      const int o = Offset(cx, cy, cz);
      if (leaf_of[c].leaf == nullptr || !leaf_of[c].IsOn(o)) continue;
      v[c] = leaf_of[c].data[o];
      *on |= 1 << c;
    }
    return *on != 0;
  }

  LeafCache& leaves_;
  static constexpr int kLog2Cells = 6;
  Cell cells_[1 << kLog2Cells];
  uint64_t samples_ = 0, fetches_ = 0;
};

// The depth interval of the surface bricks whose boxes the rays of each 2x2 block of pixels meet,
// for the blocks of rows [v0, v1) (v0 even). The slab tests run on the block's centre ray against
// each box widened by how far the block's other rays stray from it at the box's far depth
// (`pad`): the interval then holds those of all four rays, at a quarter of the work. `inv_dir`
// holds scratch for one row of blocks.
void BandBounds(const std::vector<BrickInView>& bricks, int v0, int v1, int width,
                const Eigen::Vector3f& origin_i, const Eigen::Vector3f& ray_a,
                const Eigen::Vector3f& ray_du, const Eigen::Vector3f& ray_dv,
                const BlockBounds& bounds, std::vector<float>* inv_dir) {
  const int blocks = (width + 1) / 2;
  // The slab tests run on whole groups of kLanes blocks (a brick covers a few, too few for the
  // vector loop of an exact range), so the arrays are padded to whole groups. Blocks beside a
  // brick's rectangle take the same test; the rectangle only spares work.
  constexpr int kLanes = 8;
  const int padded = (blocks + kLanes - 1) / kLanes * kLanes;
  inv_dir->resize(5 * padded);
  float* ix = inv_dir->data();
  float* iy = ix + padded;
  float* iz = iy + padded;
  float* block_near = iz + padded;
  float* block_far = block_near + padded;
  // A component that is exactly zero would give 0 * inf; a huge finite inverse gives the same
  // slab result without NaNs. Branch free, so that it runs on vector lanes.
  const auto inverse = [](float d) {
    return 1.0f / (std::abs(d) > 1e-20f ? d : std::copysign(1e-20f, d));
  };
  std::vector<const BrickInView*> in_band;
  for (const BrickInView& b : bricks) {
    if (b.v0 < v1 && b.v1 >= v0) in_band.push_back(&b);
  }
  for (int v = v0; v < v1; v += 2) {
    std::fill(block_near, block_near + padded, kFar);
    std::fill(block_far, block_far + padded, 0.0f);
    bool row_inverted = false;
    for (const BrickInView* brick : in_band) {
      const BrickInView& b = *brick;
      if (v + 1 < b.v0 || v > b.v1) continue;
      if (!row_inverted) {
        // Index-space ray direction per unit depth through the centre of block (k, v / 2).
        const float sv = v + 0.5f;
        for (int k = 0; k < padded; ++k) {
          const float su = 2.0f * k + 0.5f;
          ix[k] = inverse(ray_a.x() + su * ray_du.x() + sv * ray_dv.x());
          iy[k] = inverse(ray_a.y() + su * ray_du.y() + sv * ray_dv.y());
          iz[k] = inverse(ray_a.z() + su * ray_du.z() + sv * ray_dv.z());
        }
        row_inverted = true;
      }
      const float lx = b.lo.x() - b.pad - origin_i.x(), hx = b.hi.x() + b.pad - origin_i.x();
      const float ly = b.lo.y() - b.pad - origin_i.y(), hy = b.hi.y() + b.pad - origin_i.y();
      const float lz = b.lo.z() - b.pad - origin_i.z(), hz = b.hi.z() + b.pad - origin_i.z();
      for (int k0 = b.u0 / 2 / kLanes * kLanes; k0 <= b.u1 / 2; k0 += kLanes) {
        for (int k = k0; k < k0 + kLanes; ++k) {
          const float ax = lx * ix[k], bx = hx * ix[k];
          const float ay = ly * iy[k], by = hy * iy[k];
          const float az = lz * iz[k], bz = hz * iz[k];
          const float entry =
              std::max(std::max(std::min(ax, bx), std::min(ay, by)), std::min(az, bz));
          const float exit =
              std::min(std::min(std::max(ax, bx), std::max(ay, by)), std::max(az, bz));
          const bool hit = entry <= exit && exit > 0.0f;
          block_near[k] = std::min(block_near[k], hit ? entry : kFar);
          block_far[k] = std::max(block_far[k], hit ? exit : 0.0f);
        }
      }
    }
    DepthInterval* row = &bounds.blocks[static_cast<size_t>(v >> 1) * bounds.blocks_per_row];
    for (int k = 0; k < blocks; ++k) row[k] = {block_near[k], block_far[k]};
  }
}

// Constants of one Raycast() call shared by all rays.
struct RayFrame {
  float fx, fy, cx, cy;
  float voxel, trunc, near_clip, far_clip, min_weight;
  float max_step_m;          // largest step a sample in the band takes
  Eigen::Vector3f origin_i;  // camera centre in voxel index units
  // Index-space direction per unit depth of pixel (u, v): ray_a + u ray_du + v ray_dv.
  Eigen::Vector3f ray_a, ray_du, ray_dv;

  Eigen::Vector3f Direction(int u, int v) const {
    return ray_a + static_cast<float>(u) * ray_du + static_cast<float>(v) * ray_dv;
  }
};

// Marches rays through the grid. NOT thread safe (one per thread).
class RayCaster {
 public:
  RayCaster(const RayFrame& frame, const TsdfGrid::ConstAccessor& acc,
            const WeightGrid::ConstAccessor& weight_acc)
      : f_(frame), weight_acc_(weight_acc), leaves_(acc), cells_(leaves_) {}

  // Depth of the first front-facing zero crossing on the ray of pixel (u, v) within the depth
  // interval [near, far] of its surface bricks; 0 when there is none.
  float Cast(int u, int v, float near, float far, RaycastWork* work) {
    const Eigen::Vector3f dir_i = f_.Direction(u, v);  // index units per t
    // |dir_i| is the ray's length in voxels per unit of t.
    const float t_per_voxel = 1.0f / dir_i.norm();
    const float t_per_metre = t_per_voxel / f_.voxel;
    float t = std::max(f_.near_clip, near - t_per_voxel);
    // A sample in the last brick may step beyond it before it sees the far side of a crossing.
    const float t_end = std::min(f_.far_clip, far + t_per_voxel + f_.max_step_m * t_per_metre);
    // A step in front of the surface: 0.9 of the distance, at least half a voxel, at most 0.9 of
    // the truncation (in units of t).
    const float step_per_sdf = 0.9f * t_per_metre;
    const float min_step = 0.5f * f_.voxel * t_per_metre;
    const float max_step = 0.9f * f_.trunc * t_per_metre;
    float prev_t = -1.0f;  // last sample in front of the surface (observed, sdf > 0)
    float prev_sdf = 0.0f;
    // The trilinear value Refine() would compute at prev_t, when the march already sampled it.
    float prev_f = 0.0f;
    bool prev_f_known = false;
    int leaf_x = std::numeric_limits<int>::max(), leaf_y = 0, leaf_z = 0;
    LeafCache::Entry leaf;
    uint64_t steps = 0;
    float hit_t = 0.0f;
    // A sign change of the nearest voxels whose interpolated field never straddles zero: taken
    // only if the ray finds no real crossing behind it.
    float doubtful_t = 0.0f;
    while (t < t_end) {
      ++steps;
      const Eigen::Vector3f p = f_.origin_i + t * dir_i;
      // The nearest voxel, rounding to nearest in one instruction per axis (ties to even).
      const int ix = static_cast<int>(std::lrint(p.x()));
      const int iy = static_cast<int>(std::lrint(p.y()));
      const int iz = static_cast<int>(std::lrint(p.z()));
      if ((ix & ~7) != leaf_x || (iy & ~7) != leaf_y || (iz & ~7) != leaf_z) {
        leaf_x = ix & ~7, leaf_y = iy & ~7, leaf_z = iz & ~7;
        leaf = leaves_.Get(ix, iy, iz);
      }
      if (leaf.leaf == nullptr) {
        // No leaf: jump to where the ray leaves this leaf-sized cell.
        float t_exit = kFar;
        const int ijk[3] = {ix, iy, iz};
        for (int a = 0; a < 3; ++a) {
          if (std::abs(dir_i[a]) < 1e-9f) continue;
          const float lo = static_cast<float>(ijk[a] & ~7) - 0.5f;
          const float bound = dir_i[a] > 0 ? lo + kLeafDim : lo;
          t_exit = std::min(t_exit, (bound - p[a]) / dir_i[a]);
        }
        t += std::max(t_exit, 0.0f) + 0.01f * t_per_voxel;
        prev_t = -1.0f, prev_f_known = false;
        continue;
      }
      const int offset = Offset(ix, iy, iz);
      if (!leaf.IsOn(offset)) {
        t += t_per_voxel;
        prev_t = -1.0f, prev_f_known = false;
        continue;
      }
      float sdf = leaf.data[offset];
      // Refine()'s trilinear value at t (the nearest voxel's where the cell is incomplete), when
      // the check below computed it: the bracket ends are not sampled twice.
      float f = 0.0f;
      bool f_known = false;
      if (sdf < f_.voxel && prev_t >= 0.0f) {
        // Within a voxel of the surface the nearest voxel's sign leads the interpolated field's
        // by up to half a voxel, and can flip alone where the surface ends (edges, silhouettes):
        // the interpolated field decides. Where it keeps the ray in front, the march goes on at
        // short steps (which find its crossing if it has one); the first such place is kept as a
        // doubtful hit in case nothing better follows (a surface seen at a grazing angle).
        float interpolated;
        f = cells_.Sample(p, &interpolated) ? interpolated : sdf;
        f_known = true;
        if (sdf <= 0.0f && f > 0.0f && doubtful_t == 0.0f && Weighty(openvdb::Coord(ix, iy, iz))) {
          doubtful_t = t;
        }
        if ((f > 0.0f) != (sdf > 0.0f)) sdf = f;
      }
      if (sdf > 0.0f) {
        prev_t = t;
        prev_sdf = sdf;
        prev_f = f, prev_f_known = f_known;
        t += std::min(std::max(sdf * step_per_sdf, min_step), max_step);
        continue;
      }
      if (prev_t < 0.0f) {  // entered the inside without seeing the front: a back face
        t += t_per_voxel;
        continue;
      }
      const float f1 = f;  // sampled above: sdf <= 0 < voxel and prev_t >= 0
      const float f0 = prev_f_known ? prev_f : SampleOr(dir_i, prev_t, prev_sdf);
      bool straddled;
      const float crossing = Refine(dir_i, t_per_voxel, prev_t, f0, t, f1, &straddled);
      const bool weighty = Weighty(openvdb::Coord(ix, iy, iz));
      if (!straddled) {
        // The nearest voxels changed sign but the interpolated field does not (a corner of the
        // field, or too little of it observed): march on as from the inside, and keep this one
        // in case nothing better follows (a surface seen at a grazing angle).
        if (doubtful_t == 0.0f && weighty) doubtful_t = crossing;
        prev_t = -1.0f, prev_f_known = false;
        t += t_per_voxel;
        continue;
      }
      if (weighty) hit_t = crossing;
      break;
    }
    work->march_steps += steps;
    return hit_t > 0.0f ? hit_t : doubtful_t;
  }

  // Depth of the crossing of the ray of pixel (u, v) predicted at depth t_pred (within
  // ±half_width of it), or a negative value when there is none there: the caller marches the ray.
  // Newton steps on the trilinear field find it while at least kNewtonMinObserved of it is observed
  // (renormalised over the observed corners where some are not, as everywhere) and the ray enters
  // the surface from the front (the field falls along it); elsewhere the field must change
  // sign from + to − across [t_pred − half_width, t_pred + half_width], which is then refined as
  // by Cast().
  float Predicted(int u, int v, float t_pred, float half_width) {
    const Eigen::Vector3f dir_i = f_.Direction(u, v);
    // Steps are done below kNewtonDoneVoxels voxels: |dt| |dir_i| <= kNewtonDoneVoxels.
    const float done_sq = kNewtonDoneVoxels * kNewtonDoneVoxels / dir_i.squaredNorm();
    float t = t_pred;
    for (int step = 0; step < kNewtonSteps; ++step) {
      float f;
      Eigen::Vector3f gradient;
      if (!cells_.SampleObservedWithGradient(f_.origin_i + t * dir_i, &f, &gradient,
                                             kNewtonMinObserved)) {
        break;
      }
      const float slope = gradient.dot(dir_i);  // metres of TSDF per unit of t
      if (!(slope < 0.0f)) break;
      const float dt = -f / slope;
      t += dt;
      if (!(std::abs(t - t_pred) <= half_width)) break;
      // Newton converges quadratically: after a step this short (2 mm at 4 cm voxels) the rest is
      // about its square over the voxel, some 0.05 mm, on a trilinear field.
      if (dt * dt <= done_sq) return WeightOk(dir_i, t) ? t : -1.0f;
    }
    float f_pred;
    if (!cells_.Sample(f_.origin_i + t_pred * dir_i, &f_pred)) return -1.0f;
    float t0 = t_pred, f0 = f_pred, t1 = t_pred, f1 = f_pred;
    if (f_pred > 0.0f) {
      t1 = t_pred + half_width;
      if (!cells_.Sample(f_.origin_i + t1 * dir_i, &f1) || f1 >= 0.0f) return -1.0f;
    } else {
      t0 = t_pred - half_width;
      if (!cells_.Sample(f_.origin_i + t0 * dir_i, &f0) || f0 <= 0.0f) return -1.0f;
      if (f1 == 0.0f) return WeightOk(dir_i, t1) ? t1 : -1.0f;
    }
    bool straddled;  // it is: f0 > 0 > f1
    const float crossing = Refine(dir_i, 1.0f / dir_i.norm(), t0, f0, t1, f1, &straddled);
    return WeightOk(dir_i, crossing) ? crossing : -1.0f;
  }

  // Whether crossings need more weight than any observed voxel has.
  bool ChecksWeight() const { return f_.min_weight > 1.0f; }

  // Whether the voxel at depth t on the ray of pixel (u, v) has enough weight to count.
  bool WeightOk(int u, int v, float t) const {
    if (!ChecksWeight()) return true;
    return WeightOk(f_.Direction(u, v), t);
  }

  uint64_t samples() const { return cells_.samples(); }
  uint64_t fetches() const { return cells_.fetches(); }

 private:
  static constexpr int kNewtonSteps = 3;
  static constexpr float kNewtonDoneVoxels = 0.05f;  // a Newton step this short ends it
  // Observed share of the trilinear weight a predicted ray's Newton steps need (elsewhere its
  // crossing is bracketed, as a marched ray's is). At Sample()'s kMinObserved, 350 more of the
  // 7-Scenes test's rays (0.03 %) land over 2 mm from the marched crossing, past its limit.
  static constexpr float kNewtonMinObserved = 0.75f;

  // Whether voxel ijk has enough weight for a crossing there to count.
  bool Weighty(const openvdb::Coord& ijk) const {
    return f_.min_weight <= 1.0f || weight_acc_.getValue(ijk) >= f_.min_weight;
  }

  // Whether the voxel nearest depth t on the ray has enough weight to count (as Cast() asks of
  // the voxel where it found the inside).
  bool WeightOk(const Eigen::Vector3f& dir_i, float t) const {
    if (f_.min_weight <= 1.0f) return true;
    const Eigen::Vector3f p = f_.origin_i + t * dir_i;
    return Weighty(openvdb::Coord(static_cast<int>(std::floor(p.x() + 0.5f)),
                                  static_cast<int>(std::floor(p.y() + 0.5f)),
                                  static_cast<int>(std::floor(p.z() + 0.5f))));
  }

  // Trilinear TSDF at depth t on the ray, `fallback` where less than half of the cell is observed.
  float SampleOr(const Eigen::Vector3f& dir_i, float t, float fallback) {
    float f;
    return cells_.Sample(f_.origin_i + t * dir_i, &f) ? f : fallback;
  }

  // The crossing bracketed by nearest-voxel samples sdf(t0) > 0 >= sdf(t1), placed on the
  // trilinear field; f0, f1 are its values at t0, t1 (SampleOr() with the nearest-voxel values as
  // fallback). Newton steps where a step stays in the bracket (on the renormalised field where
  // a cell is partly observed, as at most crossings a march ends on), else false position.
  // *straddled is false (and the result the bracket's widened far end) when the interpolated ends
  // never straddle zero. Out of line so that the march loop keeps its registers.
  [[gnu::noinline]] float Refine(const Eigen::Vector3f& dir_i, float t_per_voxel, float t0,
                                 float f0, float t1, float f1, bool* straddled) {
    const auto sample = [&](float at, float fallback) { return SampleOr(dir_i, at, fallback); };
    // Nearest-voxel signs can disagree with the interpolated field by up to half a voxel: widen
    // the bracket until its interpolated ends straddle zero.
    for (int k = 0; k < 4 && f0 <= 0.0f; ++k) t0 -= 0.5f * t_per_voxel, f0 = sample(t0, 1.0f);
    for (int k = 0; k < 4 && f1 >= 0.0f; ++k) t1 += 0.5f * t_per_voxel, f1 = sample(t1, -1.0f);
    *straddled = f0 > 0.0f && f1 < 0.0f;
    if (!*straddled) return t1;
    // False position in the Illinois variant: the TSDF is clamped at the truncation, so plain
    // false position would creep toward the crossing from one side.
    float tm = t1;
    int side = 0;
    bool newton = false;
    float t_newton = 0.0f;
    for (int iter = 0; iter < 5 && f0 > 0.0f && f1 < 0.0f; ++iter) {
      tm = newton ? t_newton : t0 + (t1 - t0) * f0 / (f0 - f1);
      float fm = 0.0f;  // unobserved: taken for the crossing
      Eigen::Vector3f gradient = Eigen::Vector3f::Zero();
      const bool has_gradient =
          cells_.SampleObservedWithGradient(f_.origin_i + tm * dir_i, &fm, &gradient);
      if (std::abs(fm) < 1e-4f) break;  // within 0.1 mm
      if (fm > 0.0f) {
        t0 = tm, f0 = fm;
        if (side == 1) f1 *= 0.5f;
        side = 1;
      } else {
        t1 = tm, f1 = fm;
        if (side == -1) f0 *= 0.5f;
        side = -1;
      }
      newton = false;
      const float slope = has_gradient ? gradient.dot(dir_i) : 0.0f;
      if (slope < 0.0f) {
        t_newton = tm - fm / slope;
        if (t_newton > t0 && t_newton < t1) {
          if (std::abs(t_newton - tm) <= kNewtonDoneVoxels * t_per_voxel) return t_newton;
          newton = true;
        }
      }
    }
    return tm;
  }

  const RayFrame& f_;
  const WeightGrid::ConstAccessor& weight_acc_;
  LeafCache leaves_;
  TrilinearCells cells_;
};

// Rays of neighbouring pixels that meet one smooth surface cross it at nearly the same place: a
// tile whose corner rays agree predicts its other rays' crossings from theirs (the inverse depth
// of a plane is affine in the pixel, so bilinear interpolation of it is exact for planes). A
// prediction is a start: the crossing is bracketed on the field and refined as a marched ray's
// would be, except in tiles whose refined centre shows them flat, whose rays keep the
// interpolation. Tiles whose corners disagree (a silhouette, a miss, a grazing surface) are split
// in four, down to single pixels, which are marched, except the midpoint of an edge whose two
// corners agree and either lie in front of the tile's other two (the nearest surface spans that
// edge) or are two pixels apart (what lies in front of the midpoint and meets neither end is a
// sliver under two pixels wide): it is predicted from them.
//
// What a prediction can miss is a surface in front that no corner ray meets. A tile is
// interpolated only while its corner rays are at most kPredictSpacingVoxels apart where they meet
// the surface (anything in front as big as a voxel meets one and makes the tile disagree), and
// refined ray by ray while they are at most kRefineSpacingVoxels apart (each refinement samples
// the field at its own ray); a ray that meets a surface brick well before the corners' is marched.
// What remains are thin layers of a second crossing just in front of the surface, smaller than
// the tile: noise in real data, where 0.1 % of the 7-Scenes pixels land over 1 cm behind the
// marched crossing, against 0.004 % on the exact room
// (tests/server/map/raycast_prediction_test.cc).
//
// Works on the whole image's depth, bounds and which pixels are known; tiles that share an edge
// must not be filled at the same time. NOT thread safe.
class TileFiller {
 public:
  TileFiller(RayCaster& caster, const RayFrame& frame, int width, const BlockBounds& bounds,
             float* depth, bool* known, RaycastWork* work)
      : caster_(caster),
        f_(frame),
        width_(width),
        bounds_(bounds),
        depth_(depth),
        known_(known),
        work_(work) {}

  // The ray of pixel (u, v), marched unless known.
  void March(int u, int v) {
    const size_t i = Index(u, v);
    if (known_[i]) return;
    known_[i] = true;
    const DepthInterval& b = bounds_.At(u, v);
    if (b.Empty()) return;
    ++work_->rays_marched;
    depth_[i] = caster_.Cast(u, v, b.near, b.far, work_);
  }

  // Fills the tile with corners (u0, v0), (u1, v1), all four already known; `flat` when it is a
  // quarter of a tile shown flat at its corners, centre and edge midpoints (Predict()).
  void Fill(int u0, int v0, int u1, int v1, bool flat = false) {
    if (u1 - u0 <= 1 && v1 - v0 <= 1) return;
    if (AllMiss(u0, v0, u1, v1)) return;
    float half_width;
    bool may_interpolate;
    if (Agree(u0, v0, u1, v1, &half_width, &may_interpolate)) {
      Predict(u0, v0, u1, v1, half_width, may_interpolate, flat);
      return;
    }
    const int um = u1 - u0 > 1 ? (u0 + u1) / 2 : u0;
    const int vm = v1 - v0 > 1 ? (v0 + v1) / 2 : v0;
    // The nearer of two corners' crossings (kFar for misses).
    const auto nearer = [&](int ua, int va, int ub, int vb) {
      const float da = depth_[Index(ua, va)], db = depth_[Index(ub, vb)];
      return std::min(da > 0.0f ? da : kFar, db > 0.0f ? db : kFar);
    };
    if (um != u0) {
      Between(um, v0, u0, v0, u1, v0, nearer(u0, v1, u1, v1));
      Between(um, v1, u0, v1, u1, v1, nearer(u0, v0, u1, v0));
    }
    if (vm != v0) {
      Between(u0, vm, u0, v0, u0, v1, nearer(u1, v0, u1, v1));
      Between(u1, vm, u1, v0, u1, v1, nearer(u0, v0, u0, v1));
    }
    if (um != u0 && vm != v0) March(um, vm);
    Fill(u0, v0, um, vm);
    if (um != u0) Fill(um, v0, u1, vm);
    if (vm != v0) Fill(u0, vm, um, v1);
    if (um != u0 && vm != v0) Fill(um, vm, u1, v1);
  }

 private:
  // Tiles are interpolated while their corner rays are at most this many voxels apart on the
  // surface (and all-miss tiles settled as a whole).
  static constexpr float kPredictSpacingVoxels = 0.5f;
  // Wider tiles are predicted too while their corners are at most this many voxels apart, but
  // each of their rays is refined on the field (which checks it locally) rather than interpolated.
  static constexpr float kRefineSpacingVoxels = 2.0f;
  // Steepest depth change along a tile edge, per metre across the view, still taken for one
  // surface (about 76 degrees from facing the camera); steeper edges are split.
  static constexpr float kMaxDepthSlope = 4.0f;
  // A predicted tile's rays are interpolated when its centre ray's crossing lies this close (in
  // voxels of depth) to where the corners predict it.
  static constexpr float kInterpolateVoxels = 0.02f;

  size_t Index(int u, int v) const { return static_cast<size_t>(v) * width_ + u; }

  // Whether no ray of the tile meets a surface, settling them if so: all four corner rays miss and
  // they are at most kPredictSpacingVoxels apart as deep as any ray of the tile could meet one
  // (the far end of its surface bricks), so that a surface as big as a voxel there would have met
  // a corner ray.
  bool AllMiss(int u0, int v0, int u1, int v1) {
    if (depth_[Index(u0, v0)] > 0.0f || depth_[Index(u1, v0)] > 0.0f ||
        depth_[Index(u0, v1)] > 0.0f || depth_[Index(u1, v1)] > 0.0f) {
      return false;
    }
    const float spacing = std::max((u1 - u0) / f_.fx, (v1 - v0) / f_.fy);
    const float deepest = kPredictSpacingVoxels * f_.voxel / spacing;
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        const size_t i = Index(u, v);
        const DepthInterval& b = bounds_.At(u, v);
        if (!known_[i] && !b.Empty() && b.far > deepest) return false;
      }
    }
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) known_[Index(u, v)] = true;  // depth_ stays 0: no hit
    }
    return true;
  }

  // Settles the ray of pixel (u, v) with the crossing predicted at depth t_pred (within
  // ±half_width of it), or marches it when it meets a surface brick before earliest_near (or none:
  // March() settles those) or the prediction fails.
  void Settle(int u, int v, float t_pred, float half_width, float earliest_near) {
    const size_t i = Index(u, v);
    const DepthInterval& b = bounds_.At(u, v);
    const float d =
        b.Empty() || b.near < earliest_near ? -1.0f : caster_.Predicted(u, v, t_pred, half_width);
    if (d < 0.0f) {
      March(u, v);
      return;
    }
    SetRefined(i, d);
  }

  // Records crossing d of pixel i, predicted from neighbours and refined on the field.
  void SetRefined(size_t i, float d) {
    known_[i] = true;
    depth_[i] = d;
    ++work_->rays_predicted;
    ++work_->rays_marched;
  }

  // Whether crossings at depths da and db of two rays `across` metres apart (at the farther depth)
  // may lie on one surface: their depths differ by at most kMaxDepthSlope across, plus half a
  // voxel.
  bool OneSurface(float da, float db, float across) const {
    return std::abs(da - db) <= kMaxDepthSlope * across + 0.5f * f_.voxel;
  }

  // The ray of pixel (u, v) midway along the edge between corners a and b of a tile whose
  // corners do not agree, the other two corners' nearer crossing `other_near`: predicted from a
  // and b where they agree and lie in front of the other two (the tile's nearest surface spans
  // the edge) or are two pixels apart, else marched.
  void Between(int u, int v, int ua, int va, int ub, int vb, float other_near) {
    if (known_[Index(u, v)]) return;
    const float da = depth_[Index(ua, va)], db = depth_[Index(ub, vb)];
    const float far_ab = std::max(da, db);
    const float across = std::max(std::abs(ub - ua) / f_.fx, std::abs(vb - va) / f_.fy) * far_ab;
    const bool agree = da > 0.0f && db > 0.0f && across <= kRefineSpacingVoxels * f_.voxel &&
                       OneSurface(da, db, across);
    const bool two_pixels = std::abs(ub - ua) + std::abs(vb - va) <= 2;
    if (!agree || (far_ab > other_near && !two_pixels)) {
      March(u, v);
      return;
    }
    const float half_width = 0.5f * f_.voxel + 0.5f * std::abs(da - db);
    const float earliest_near =
        std::min(bounds_.At(ua, va).near, bounds_.At(ub, vb).near) - half_width - f_.voxel;
    Settle(u, v, 2.0f / (1.0f / da + 1.0f / db), half_width, earliest_near);
  }

  // Whether the four corners lie on one smooth surface, the bracket half-width (depth) that
  // holds the crossings inside the tile, and whether the corners are close enough together for
  // the tile's rays to be interpolated rather than refined.
  bool Agree(int u0, int v0, int u1, int v1, float* half_width, bool* may_interpolate) const {
    const float d00 = depth_[Index(u0, v0)], d10 = depth_[Index(u1, v0)];
    const float d01 = depth_[Index(u0, v1)], d11 = depth_[Index(u1, v1)];
    if (!(d00 > 0.0f && d10 > 0.0f && d01 > 0.0f && d11 > 0.0f)) return false;
    const float d_max = std::max(std::max(d00, d10), std::max(d01, d11));
    // Corner rays' distance apart at the far corner's depth, along u and v.
    const float across_u = (u1 - u0) * d_max / f_.fx, across_v = (v1 - v0) * d_max / f_.fy;
    const float across = std::max(across_u, across_v);
    if (across > kRefineSpacingVoxels * f_.voxel) return false;
    *may_interpolate = across <= kPredictSpacingVoxels * f_.voxel;
    if (!OneSurface(d00, d10, across_u) || !OneSurface(d01, d11, across_u) ||
        !OneSurface(d00, d01, across_v) || !OneSurface(d10, d11, across_v)) {
      return false;
    }
    const float slack = 0.5f * f_.voxel;
    // A plane's inverse depth is affine: both diagonals then meet at the centre. How far apart
    // they land measures the surface's bend over the tile.
    const float bend =
        std::abs(2.0f / (1.0f / d00 + 1.0f / d11) - 2.0f / (1.0f / d10 + 1.0f / d01));
    if (bend > slack) return false;
    *half_width = slack + bend;
    return true;
  }

  // Predicts the rays of a tile whose corners agree. The centre ray, refined on the field, tests
  // the corners' prediction first: where it lands within kInterpolateVoxels of it and the tile
  // `may_interpolate` (its corners are close enough together), the tile is as flat as a plane at
  // that scale, and its other rays take the corners' interpolation (corrected to pass through the
  // centre's crossing) without sampling the field. Elsewhere the tile's edge midpoints are
  // refined too and its quarters are filled in turn; a tile of 2 px refines its rays one by one.
  // Where the centre and the midpoints all land within kInterpolateVoxels of the corners'
  // prediction, the quarters are known `flat` and interpolated from their corners without a
  // centre of their own, when close enough together.
  void Predict(int u0, int v0, int u1, int v1, float half_width, bool may_interpolate, bool flat) {
    const float w00 = 1.0f / depth_[Index(u0, v0)], w10 = 1.0f / depth_[Index(u1, v0)];
    const float w01 = 1.0f / depth_[Index(u0, v1)], w11 = 1.0f / depth_[Index(u1, v1)];
    // A ray that meets a surface brick well before the corner rays meet theirs may see a sliver
    // of a nearer surface between them (a convex edge seen at a grazing angle): it is marched.
    const float earliest_near =
        std::min(std::min(bounds_.At(u0, v0).near, bounds_.At(u1, v0).near),
                 std::min(bounds_.At(u0, v1).near, bounds_.At(u1, v1).near)) -
        half_width - f_.voxel;
    const float inv_du = 1.0f / static_cast<float>(std::max(1, u1 - u0));
    const float inv_dv = 1.0f / static_cast<float>(std::max(1, v1 - v0));
    // The corners' bilinear inverse depth at pixel (u, v).
    const auto corners_w = [&](int u, int v) {
      const float a = (u - u0) * inv_du, b = (v - v0) * inv_dv;
      const float w0 = w00 + b * (w01 - w00), w1 = w10 + b * (w11 - w10);
      return w0 + a * (w1 - w0);
    };
    const auto settle = [&](int u, int v) {
      if (!known_[Index(u, v)]) Settle(u, v, 1.0f / corners_w(u, v), half_width, earliest_near);
    };
    const int uc = (u0 + u1) / 2, vc = (v0 + v1) / 2;
    // Whether pixel (u, v)'s crossing lies where the corners predict it.
    const auto as_predicted = [&](int u, int v) {
      const float d = depth_[Index(u, v)];
      return d > 0.0f && std::abs(d - 1.0f / corners_w(u, v)) <= kInterpolateVoxels * f_.voxel;
    };
    // Inverse-depth correction at the centre, spread over the tile as 16 a (1 - a) b (1 - b):
    // the interpolation then meets the centre's crossing and stays continuous with neighbours.
    float bubble = 0.0f;
    bool interpolate = flat && may_interpolate;
    if (!interpolate && uc != u0 && vc != v0 && !known_[Index(uc, vc)]) {
      settle(uc, vc);
      const float w_pred = corners_w(uc, vc), d = depth_[Index(uc, vc)];
      if (may_interpolate && as_predicted(uc, vc)) {
        interpolate = true;
        const float a = (uc - u0) * inv_du, b = (vc - v0) * inv_dv;
        bubble = (1.0f / d - w_pred) / (16.0f * a * (1.0f - a) * b * (1.0f - b));
      } else if (u1 - u0 > 2 || v1 - v0 > 2) {
        settle(uc, v0), settle(uc, v1), settle(u0, vc), settle(u1, vc);
        const bool quarters_flat = as_predicted(uc, vc) && as_predicted(uc, v0) &&
                                   as_predicted(uc, v1) && as_predicted(u0, vc) &&
                                   as_predicted(u1, vc);
        Fill(u0, v0, uc, vc, quarters_flat);
        Fill(uc, v0, u1, vc, quarters_flat);
        Fill(u0, vc, uc, v1, quarters_flat);
        Fill(uc, vc, u1, v1, quarters_flat);
        return;
      }
    }
    if (!interpolate) {
      for (int v = v0; v <= v1; ++v) {
        for (int u = u0; u <= u1; ++u) settle(u, v);
      }
      return;
    }
    // The corners' interpolation, corrected by the bubble, of row v at column u0 + k.
    struct Row {
      float w_left, w_right, bubble_v;
      float Depth(int k, float inv_du) const {
        const float a = static_cast<float>(k) * inv_du;
        return 1.0f / (w_left + a * (w_right - w_left) + bubble_v * a * (1.0f - a));
      }
    };
    const auto row = [&](int v) {
      const float b = (v - v0) * inv_dv;
      return Row{w00 + b * (w01 - w00), w10 + b * (w11 - w10), 16.0f * bubble * b * (1.0f - b)};
    };
    // The rays that must not take the interpolation go first (usually none): those that meet no
    // surface brick or one well before the corners' (a sliver in front) are settled, and where
    // crossings need weight, those whose voxel lacks it are marched.
    const bool check_weight = caster_.ChecksWeight();
    if (check_weight || !BoundsAllow(u0, v0, u1, v1, earliest_near)) {
      for (int v = v0; v <= v1; ++v) {
        for (int u = u0; u <= u1; ++u) {
          if (known_[Index(u, v)]) continue;
          const DepthInterval& bounds = bounds_.At(u, v);
          if (bounds.Empty() || bounds.near < earliest_near) {
            settle(u, v);
          } else if (check_weight && !caster_.WeightOk(u, v, row(v).Depth(u - u0, inv_du))) {
            March(u, v);
          }
        }
      }
    }
    // The others, a row at a time.
    uint64_t interpolated = 0;
    for (int v = v0; v <= v1; ++v) {
      const Row r = row(v);
      float* depth = depth_ + Index(u0, v);
      bool* known = known_ + Index(u0, v);
      const int n = u1 - u0 + 1;
      // The divisions on vector lanes (a tile spans at most kBandRows columns), then the row's
      // unknown pixels take them.
      float row_depth[kBandRows + 1];
      for (int k = 0; k < n; ++k) row_depth[k] = r.Depth(k, inv_du);
      for (int k = 0; k < n; ++k) {
        if (known[k]) continue;
        known[k] = true;
        depth[k] = row_depth[k];
        ++interpolated;
      }
    }
    // Booked once: the counters would otherwise be reloaded around every pixel's stores.
    work_->rays_interpolated += interpolated;
    work_->rays_predicted += interpolated;
    work_->rays_marched += interpolated;
  }

  // Whether every ray of the tile meets a surface brick, none much before earliest_near.
  bool BoundsAllow(int u0, int v0, int u1, int v1, float earliest_near) const {
    bool allow = true;
    for (int v = v0 & ~1; v <= v1; v += 2) {
      for (int u = u0 & ~1; u <= u1; u += 2) {
        const DepthInterval& b = bounds_.At(u, v);
        allow &= !b.Empty() && b.near >= earliest_near;
      }
    }
    return allow;
  }

  RayCaster& caster_;
  const RayFrame& f_;
  const int width_;
  const BlockBounds& bounds_;
  float* depth_;
  bool* known_;  // depth_ holds the pixel's result
  RaycastWork* work_;
};

// Lambertian shade of each pixel of a row of the depth image: 0.25 + 0.75 |cos| between the
// normal and the viewing ray, 0.6 where no normal is found, 0.25 where it degenerates. The
// normal crosses the tangents to the next pixel along the row and down the column (else the
// previous one) on the same surface (within a voxel or two of depth). `d`, `d_up` and `d_down`
// are the row and its neighbours, readable at [-1, width] (0: no surface); `x_per_z` likewise;
// y, y_up and y_down are the rows' y / z. Branch free, so that it runs on vector lanes.
void ShadeRow(const float* d, const float* d_up, const float* d_down, int width,
              const float* x_per_z, float y, float y_up, float y_down, float voxel, float* shade) {
  for (int u = 0; u < width; ++u) {
    const float z = d[u], zr = d[u + 1], zl = d[u - 1], zd = d_down[u], zu = d_up[u];
    const float near_depth = 2.0f * voxel + 0.02f * z;
    const bool same_r = (zr > 0.0f) & (std::abs(zr - z) < near_depth);
    const bool same_l = (zl > 0.0f) & (std::abs(zl - z) < near_depth);
    const bool same_d = (zd > 0.0f) & (std::abs(zd - z) < near_depth);
    const bool same_u = (zu > 0.0f) & (std::abs(zu - z) < near_depth);
    const float x = x_per_z[u], x_r = x_per_z[u + 1], x_l = x_per_z[u - 1];
    const float px = x * z, py = y * z;
    const float tux = same_r ? x_r * zr - px : px - x_l * zl;
    const float tuy = same_r ? y * zr - py : py - y * zl;
    const float tuz = same_r ? zr - z : z - zl;
    const float tvx = same_d ? x * zd - px : px - x * zu;
    const float tvy = same_d ? y_down * zd - py : py - y_up * zu;
    const float tvz = same_d ? zd - z : z - zu;
    const float nx = tuy * tvz - tuz * tvy, ny = tuz * tvx - tux * tvz, nz = tux * tvy - tuy * tvx;
    // |cos| with one square root.
    const float norms = (nx * nx + ny * ny + nz * nz) * (px * px + py * py + z * z);
    const float cosine = std::abs(nx * px + ny * py + nz * z) / std::sqrt(norms);
    const float lit = norms > 0.0f ? 0.25f + 0.75f * cosine : 0.25f;
    shade[u] = ((same_r | same_l) & (same_d | same_u)) ? lit : 0.6f;
  }
}

}  // namespace

RenderedView TsdfMap::Raycast(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C_d,
                              const RaycastOptions& options) const {
  RenderedView view;
  // Both images are cleared by the passes that write them, band by band in parallel.
  view.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1);
  view.shaded_bgr = cv::Mat(cam.height, cam.width, CV_8UC3);
  const float voxel = static_cast<float>(options_.voxel_size_m);
  const float inv_voxel = 1.0f / voxel;
  const float trunc = static_cast<float>(options_.truncation_m());
  const float near_clip = static_cast<float>(std::max(0.01, options_.min_depth_m * 0.5));
  const float far_clip = static_cast<float>(options.max_range_m);
  const float min_weight = static_cast<float>(options.min_weight);
  const Eigen::Isometry3f T_W_C = T_W_C_d.cast<float>();
  const BoxProjector projector(cam, T_W_C.inverse(), voxel, near_clip, far_clip);
  const std::vector<BrickInView> bricks =
      SurfaceBricksInView(*grids_->tsdf, grids_->surface_bricks, projector, *grids_->arena);

  const float fx = static_cast<float>(cam.fx), fy = static_cast<float>(cam.fy);
  const float cx = static_cast<float>(cam.cx), cy = static_cast<float>(cam.cy);
  const Eigen::Matrix3f R_W_C = T_W_C.linear();
  const Eigen::Vector3f origin_i = T_W_C.translation() * inv_voxel;
  // Index-space direction per unit depth of pixel (u, v) is ray_a + u ray_du + v ray_dv.
  const Eigen::Vector3f ray_a = R_W_C * Eigen::Vector3f(-cx / fx, -cy / fy, 1.0f) * inv_voxel;
  const Eigen::Vector3f ray_du = R_W_C.col(0) * (inv_voxel / fx);
  const Eigen::Vector3f ray_dv = R_W_C.col(1) * (inv_voxel / fy);
  // Largest step a sample in the band can take, in metres: a ray may leave its last brick by that
  // much before it sees the far side of a crossing.
  const float max_step_m = std::max(0.9f * trunc, 0.5f * voxel);
  const RayFrame ray_frame{fx,       fy,         cx,         cy,       voxel, trunc,  near_clip,
                           far_clip, min_weight, max_step_m, origin_i, ray_a, ray_du, ray_dv};
  const int width = cam.width, height = cam.height;
  const int bands = (height + kBandRows - 1) / kBandRows;
  // Depth interval of the surface bricks each 2x2 block's rays meet (BlockBounds).
  // Per-thread scratch kept across calls: fresh megabyte buffers cost a page fault per 4 KiB.
  thread_local RaycastScratch buffers;
  const size_t pixels = static_cast<size_t>(width) * height;
  const int blocks_per_row = (width + 1) / 2;
  buffers.bounds.resize(static_cast<size_t>(blocks_per_row) * ((height + 1) / 2));
  const BlockBounds bounds{buffers.bounds.data(), blocks_per_row};
  const bool predict = options.predict_from_neighbours;
  // Tile corners: every kBandRows-th column and row, and the last ones.
  const auto corner = [](int i, int n) { return i % kBandRows == 0 || i == n - 1; };
  // Shading: normals from the depth image, colour from the nearest voxel. Row v is shaded once
  // rows v - 1, v, v + 1 are final: with prediction, by the tile rows of pass 2 as they finish
  // (their depth still in cache), else after pass 1.
  std::vector<size_t> row_hits(height, 0);
  // Camera-frame x / z of each column (one more either side) and y / z of each row: points
  // without divisions.
  std::vector<float> x_per_z(width + 2), y_per_z(height);
  // World point per voxel of camera point (x, y, z): rows of R_W_C, then t_W_C, over the voxel.
  float r[12];
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) r[3 * a + b] = R_W_C(a, b) * inv_voxel;
    r[9 + a] = T_W_C.translation()[a] * inv_voxel;
  }
  for (int u = -1; u <= width; ++u) x_per_z[u + 1] = (u - cx) / fx;
  for (int v = 0; v < height; ++v) y_per_z[v] = (v - cy) / fy;
  // Shades rows [v_begin, v_end).
  const auto shade_rows = [&](int v_begin, int v_end) {
    ColourGrid::ConstAccessor colour_acc = grids_->colour->getConstAccessor();
    // A copy: the loops' stores could alias the captured one, which would be reread each pixel.
    const int width = cam.width;
    // Depths of the row and the rows above and below, with a miss either side of each row and
    // in place of the rows beyond the image border; the row's shades.
    std::vector<float> padded(3 * (width + 2), 0.0f), shades(width);
    std::vector<int> voxels(3 * width);
    int* voxel_x = voxels.data();
    int* voxel_y = voxel_x + width;
    int* voxel_z = voxel_y + width;
    for (int v = v_begin; v < v_end; ++v) {
      float* d = padded.data() + 1;
      float* d_up = d + width + 2;
      float* d_down = d_up + width + 2;
      std::copy_n(view.depth_m.ptr<float>(v), width, d);
      if (v > 0) {
        std::copy_n(view.depth_m.ptr<float>(v - 1), width, d_up);
      } else {
        std::fill_n(d_up, width, 0.0f);
      }
      if (v + 1 < height) {
        std::copy_n(view.depth_m.ptr<float>(v + 1), width, d_down);
      } else {
        std::fill_n(d_down, width, 0.0f);
      }
      ShadeRow(d, d_up, d_down, width, x_per_z.data() + 1, y_per_z[v],
               v > 0 ? y_per_z[v - 1] : 0.0f, v + 1 < height ? y_per_z[v + 1] : 0.0f, voxel,
               shades.data());
      // The voxel nearest each pixel's point, on vector lanes (a miss gets the camera's, unread).
      const float y = y_per_z[v];
      for (int u = 0; u < width; ++u) {
        const float z = d[u], px = x_per_z[u + 1] * z, py = y * z;
        // nearbyint and an exact conversion, which vectorise (lrint's long does not).
        const auto nearest = [&](int a) {
          return static_cast<int>(
              std::nearbyint(r[3 * a] * px + r[3 * a + 1] * py + r[3 * a + 2] * z + r[9 + a]));
        };
        voxel_x[u] = nearest(0);
        voxel_y[u] = nearest(1);
        voxel_z[u] = nearest(2);
      }
      // A voxel spans several pixels: its colour is looked up once for a run of them.
      cv::Vec3b* out = view.shaded_bgr.ptr<cv::Vec3b>(v);
      openvdb::Coord last(std::numeric_limits<int>::max());
      Eigen::Vector3f bgr = Eigen::Vector3f::Zero();
      size_t row_hit_count = 0;
      for (int u = 0; u < width; ++u) {
        if (d[u] <= 0.0f) {
          out[u] = cv::Vec3b(0, 0, 0);
          continue;
        }
        ++row_hit_count;
        const openvdb::Coord ijk(voxel_x[u], voxel_y[u], voxel_z[u]);
        if (ijk != last) {
          last = ijk;
          int32_t packed;
          if (!colour_acc.probeValue(ijk, packed)) packed = kUncoloured;
          bgr = Eigen::Vector3f(UnpackB(packed), UnpackG(packed), UnpackR(packed));
        }
        for (int c = 0; c < 3; ++c) {
          out[u][c] = static_cast<uint8_t>(std::min(255.0f, bgr[c] * shades[u] + 0.5f));
        }
      }
      row_hits[v] = row_hit_count;
    }
  };
  const int tile_rows = std::max(1, (height - 1 + kBandRows - 1) / kBandRows);
  // Pixel rows [v0, v1] of tile row k: neighbouring tile rows share their edge row.
  const auto tile_span = [&](int k) {
    const int v0 = k * kBandRows;
    return std::pair<int, int>(v0, std::min(height - 1, v0 + kBandRows));
  };
  // Work of each task: pass 1's bands, then (with prediction) pass 2's tile rows.
  std::vector<RaycastWork> task_work(bands + (predict ? tile_rows : 0));
  // A caster per thread for the whole call, so that its caches stay warm from task to task.
  struct ThreadCaster {
    ThreadCaster(const TsdfGrid& tsdf, const WeightGrid& weight, const RayFrame& frame)
        : acc(tsdf.getConstAccessor()),
          weight_acc(weight.getConstAccessor()),
          caster(frame, acc, weight_acc) {}
    TsdfGrid::ConstAccessor acc;
    WeightGrid::ConstAccessor weight_acc;
    RayCaster caster;  // refers to the accessors: never moved
  };
  tbb::enumerable_thread_specific<std::unique_ptr<ThreadCaster>> casters;
  // Runs body(caster, work) for task `task` on this thread's caster and books the caster's
  // trilinear samples and fetches to the task's work.
  const auto run = [&](int task, const auto& body) {
    std::unique_ptr<ThreadCaster>& mine = casters.local();
    if (mine == nullptr) {
      mine = std::make_unique<ThreadCaster>(*grids_->tsdf, *grids_->weight, ray_frame);
    }
    RayCaster& caster = mine->caster;
    RaycastWork& work = task_work[task];
    const uint64_t samples_before = caster.samples(), fetches_before = caster.fetches();
    body(caster, work);
    work.trilinear_samples += caster.samples() - samples_before;
    work.cell_fetches += caster.fetches() - fetches_before;
  };
  float* depth = view.depth_m.ptr<float>(0);  // a fresh cv::Mat: rows are contiguous
  // Which pixels hold their result, and the corner columns (prediction only).
  bool* known = nullptr;
  std::vector<int> corner_columns;
  if (predict) {
    if (buffers.known_size < pixels) {
      buffers.known = std::make_unique<bool[]>(pixels);
      buffers.known_size = pixels;
    }
    known = buffers.known.get();
    for (int u = 0; u < width; ++u) {
      if (corner(u, width)) corner_columns.push_back(u);
    }
  }
  // Rays are parametrised by depth t along the optical axis: point = origin + t * dir.
  // Pass 1, by bands of rows: the bounds, then the tile corners' rays (every ray without
  // prediction).
  const auto cast_band = [&](int band, RayCaster& caster, RaycastWork& work) {
    const int v0 = band * kBandRows, v1 = std::min(height, v0 + kBandRows);
    std::vector<float> scratch;
    const auto start = std::chrono::steady_clock::now();
    BandBounds(bricks, v0, v1, width, origin_i, ray_a, ray_du, ray_dv, bounds, &scratch);
    work.bounds_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    std::fill_n(depth + static_cast<size_t>(v0) * width, static_cast<size_t>(v1 - v0) * width,
                0.0f);
    if (predict) {
      std::fill_n(known + static_cast<size_t>(v0) * width, static_cast<size_t>(v1 - v0) * width,
                  false);
    }
    for (int v = v0; v < v1; ++v) {
      if (predict && !corner(v, height)) continue;
      float* depth_row = depth + static_cast<size_t>(v) * width;
      for (int u = 0; u < width; ++u) {
        if (predict && !corner(u, width)) continue;
        if (predict) known[static_cast<size_t>(v) * width + u] = true;
        const DepthInterval& b = bounds.At(u, v);
        if (b.Empty()) continue;
        ++work.rays_marched;
        depth_row[u] = caster.Cast(u, v, b.near, b.far, &work);
      }
    }
  };
  if (!predict) {
    grids_->arena->execute([&] {
      tbb::parallel_for(
          tbb::blocked_range<int>(0, bands, 1), [&](const tbb::blocked_range<int>& r) {
            for (int band = r.begin(); band != r.end(); ++band) {
              run(band,
                  [&](RayCaster& caster, RaycastWork& work) { cast_band(band, caster, work); });
            }
          });
      tbb::parallel_for(
          tbb::blocked_range<int>(0, height, 8),
          [&](const tbb::blocked_range<int>& rows) { shade_rows(rows.begin(), rows.end()); });
    });
  } else {
    // Pass 2, by rows of tiles: the rays between the corners (TileFiller), then the shading of
    // the rows that are final. Neighbouring tile rows share a row of pixels, so an odd tile row
    // waits for the even ones either side, and reuses the rays they cast on the shared rows; the
    // even ones shade their inner rows, the odd ones theirs with the shared rows. Each task runs
    // as soon as what it reads is final: a tile row needs the bands it spans (their bounds and
    // corners), an odd one also its even neighbours, and nothing waits for a whole pass.
    const auto fill_tile_row = [&](int k, RayCaster& caster, RaycastWork& work) {
      const auto [v0, v1] = tile_span(k);
      TileFiller filler(caster, ray_frame, width, bounds, depth, known, &work);
      for (size_t c = 0; c + 1 < std::max<size_t>(2, corner_columns.size()); ++c) {
        const int u0 = corner_columns[c];
        const int u1 = corner_columns[std::min(c + 1, corner_columns.size() - 1)];
        filler.Fill(u0, v0, u1, v1);
      }
      const bool own_edges = k % 2 == 1;
      shade_rows(own_edges || v0 == 0 ? v0 : v0 + 1, own_edges || v1 == height - 1 ? v1 + 1 : v1);
    };
    // Tasks [0, bands) are the bands, bands + k tile row k.
    const int tasks = bands + tile_rows;
    std::vector<std::vector<int>> dependents(tasks);
    const auto pending = std::make_unique<std::atomic<int>[]>(tasks);
    std::vector<int> before;  // the tasks tile row k waits for
    for (int k = 0; k < tile_rows; ++k) {
      const auto [v0, v1] = tile_span(k);
      before.clear();
      for (int band = v0 / kBandRows; band <= v1 / kBandRows; ++band) before.push_back(band);
      if (k % 2 == 1) {
        before.push_back(bands + k - 1);
        if (k + 1 < tile_rows) before.push_back(bands + k + 1);
      }
      for (int task : before) dependents[task].push_back(bands + k);
      pending[bands + k].store(static_cast<int>(before.size()), std::memory_order_relaxed);
    }
    std::vector<int> first(bands);
    std::iota(first.begin(), first.end(), 0);
    grids_->arena->execute([&] {
      tbb::parallel_for_each(first.begin(), first.end(), [&](int task, tbb::feeder<int>& feeder) {
        run(task, [&](RayCaster& caster, RaycastWork& work) {
          if (task < bands) {
            cast_band(task, caster, work);
          } else {
            fill_tile_row(task - bands, caster, work);
          }
        });
        for (int next : dependents[task]) {
          if (pending[next].fetch_sub(1, std::memory_order_acq_rel) == 1) feeder.add(next);
        }
      });
    });
  }
  for (const RaycastWork& w : task_work) {
    view.work.rays_marched += w.rays_marched;
    view.work.rays_predicted += w.rays_predicted;
    view.work.rays_interpolated += w.rays_interpolated;
    view.work.march_steps += w.march_steps;
    view.work.trilinear_samples += w.trilinear_samples;
    view.work.cell_fetches += w.cell_fetches;
    view.work.bounds_ms += w.bounds_ms;
  }

  size_t hits = 0;
  for (size_t h : row_hits) hits += h;
  view.hit_fraction = static_cast<double>(hits) / (static_cast<double>(cam.width) * cam.height);
  return view;
}

}  // namespace paintbrush::map
