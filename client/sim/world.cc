#include "client/sim/world.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <mutex>
#include <numbers>
#include <opencv2/core/utility.hpp>
#include <utility>

#include "client/sim/primitive_intersection.h"
#include "client/sim/procedural_texture.h"
#include "client/sim/view_culling.h"
#include "common/parallel.h"

namespace paintbrush::client::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxPrimitives = 65534;     // surface ids are 16-bit, 0 is the sky
constexpr double kWideFootprintM2 = 240;  // primitives covering more are tested once per ray

bool IsRotation(const Eigen::Matrix3d& R) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
         R.determinant() > 0;
}

// Half extents of the world-axis-aligned box around a primitive (bounded shapes only).
Eigen::Vector3d WorldHalfExtents(const Primitive& p) {
  switch (p.shape) {
    case Shape::kSphere:
      return Eigen::Vector3d::Constant(p.half_extents.x());
    case Shape::kCylinder: {
      const Eigen::Vector3d h(p.half_extents.x(), p.half_extents.x(), p.half_extents.z());
      return p.R_W_P.cwiseAbs() * h;
    }
    case Shape::kQuad: {
      const Eigen::Vector3d h(p.half_extents.x(), p.half_extents.y(), 0.0);
      return p.R_W_P.cwiseAbs() * h;
    }
    default:
      return p.R_W_P.cwiseAbs() * p.half_extents;
  }
}

// Mat allocator of the render images: keeps the pixel buffers of released images (up to
// kMaxCachedBytes) and hands them to the next images of the same byte size. A frame's images are
// ~10 MB that the caller typically drops before the next frame; from fresh memory every page
// faults in again (~12 % of a frame's time). Every pixel of a render image is written, so
// recycled contents never show. Thread safe.
class RecyclingAllocator final : public cv::MatAllocator {
 public:
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data0, size_t* step,
                         cv::AccessFlag flags, cv::UMatUsageFlags usage) const override {
    if (data0 != nullptr) {
      return cv::Mat::getStdAllocator()->allocate(dims, sizes, type, data0, step, flags, usage);
    }
    size_t total = CV_ELEM_SIZE(type);
    for (int i = dims - 1; i >= 0; --i) {
      if (step != nullptr) step[i] = total;
      total *= sizes[i];
    }
    void* data = nullptr;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      for (size_t k = 0; k < free_.size(); ++k) {
        if (free_[k].first != total) continue;
        data = free_[k].second;
        cached_bytes_ -= total;
        free_[k] = free_.back();
        free_.pop_back();
        break;
      }
    }
    if (data == nullptr) data = cv::fastMalloc(total);
    auto* u = new cv::UMatData(this);
    u->data = u->origdata = static_cast<uchar*>(data);
    u->size = total;
    return u;
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag, cv::UMatUsageFlags) const override {
    return u != nullptr;
  }
  void deallocate(cv::UMatData* u) const override {
    if (u == nullptr) return;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      if (cached_bytes_ + u->size <= kMaxCachedBytes) {
        free_.emplace_back(u->size, u->origdata);
        cached_bytes_ += u->size;
        u->origdata = nullptr;
      }
    }
    if (u->origdata != nullptr) cv::fastFree(u->origdata);
    delete u;
  }

 private:
  static constexpr size_t kMaxCachedBytes = size_t{64} << 20;  // a few frames' worth
  mutable std::mutex mutex_;
  mutable std::vector<std::pair<size_t, void*>> free_;  // byte size, buffer
  mutable size_t cached_bytes_ = 0;
};

// Never destroyed: images may outlive every World and be released during static destruction.
cv::MatAllocator* RenderAllocator() {
  static RecyclingAllocator* const allocator = new RecyclingAllocator;
  return allocator;
}

// An image of the render's own allocator.
void CreateImage(int rows, int cols, int type, cv::Mat* image) {
  image->allocator = RenderAllocator();
  image->create(rows, cols, type);
}

cv::Vec3b ToBgr(const Eigen::Vector3f& c) {
  return {cv::saturate_cast<uchar>(c.x()), cv::saturate_cast<uchar>(c.y()),
          cv::saturate_cast<uchar>(c.z())};
}

}  // namespace

Result<World> World::Create(std::vector<ClassInfo> classes, uint8_t background_class,
                            std::vector<Material> materials, std::vector<Primitive> primitives,
                            std::vector<WorldObject> objects, Lighting lighting) {
  if (classes.empty()) return Status(StatusCode::kInvalidArgument, "world: no class table");
  World world;
  world.class_index_.assign(256, -1);
  for (size_t i = 0; i < classes.size(); ++i) {
    if (world.class_index_[classes[i].id] >= 0) {
      return Status(StatusCode::kInvalidArgument,
                    "world: class id " + std::to_string(classes[i].id) + " appears twice");
    }
    world.class_index_[classes[i].id] = static_cast<int16_t>(i);
  }
  if (world.class_index_[background_class] < 0) {
    return Status(StatusCode::kInvalidArgument, "world: background class not in the table");
  }
  if (primitives.size() > static_cast<size_t>(kMaxPrimitives)) {
    return Status(StatusCode::kInvalidArgument, "world: " + std::to_string(primitives.size()) +
                                                    " primitives, at most " +
                                                    std::to_string(kMaxPrimitives));
  }
  for (size_t i = 0; i < primitives.size(); ++i) {
    const Primitive& p = primitives[i];
    const std::string where = "world: primitive " + std::to_string(i) + ": ";
    if (p.material >= materials.size()) {
      return Status(StatusCode::kInvalidArgument, where + "material index out of range");
    }
    if (world.class_index_[p.class_id] < 0) {
      return Status(StatusCode::kInvalidArgument,
                    where + "class id " + std::to_string(p.class_id) + " not in the table");
    }
    if (!IsRotation(p.R_W_P) || !p.centre_W.allFinite()) {
      return Status(StatusCode::kInvalidArgument, where + "pose is not rigid and finite");
    }
    const bool flat = p.shape == Shape::kQuad, unbounded = p.shape == Shape::kPlane;
    if (!unbounded && !(p.half_extents.x() > 0 && (p.half_extents.y() > 0) &&
                        (flat || p.half_extents.z() > 0) && p.half_extents.allFinite())) {
      return Status(StatusCode::kInvalidArgument, where + "extents must be positive and finite");
    }
  }
  world.classes_ = std::move(classes);
  world.background_class_ = background_class;
  world.materials_ = std::move(materials);
  world.primitives_ = std::move(primitives);
  world.objects_ = std::move(objects);
  world.lighting_ = std::move(lighting);
  world.lighting_.to_sun_W.normalize();
  world.R_P_W_.reserve(world.primitives_.size());
  for (const Primitive& p : world.primitives_) {
    world.R_P_W_.push_back(p.R_W_P.transpose());
    world.axis_aligned_.push_back(p.R_W_P == Eigen::Matrix3d::Identity() ? 1 : 0);
  }
  world.BuildGrid();
  return world;
}

void World::BuildGrid() {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(kInf), hi = Eigen::Vector3d::Constant(-kInf);
  std::vector<int> bounded;
  for (size_t i = 0; i < primitives_.size(); ++i) {
    if (primitives_[i].shape == Shape::kPlane) {
      unbounded_.push_back(static_cast<int>(i));
      continue;
    }
    bounded.push_back(static_cast<int>(i));
    const Eigen::Vector3d h = WorldHalfExtents(primitives_[i]);
    lo = lo.cwiseMin(primitives_[i].centre_W - h);
    hi = hi.cwiseMax(primitives_[i].centre_W + h);
  }
  bounds_lo_.assign(primitives_.size(), Eigen::Vector3d::Constant(kInf));
  bounds_hi_.assign(primitives_.size(), Eigen::Vector3d::Constant(-kInf));
  for (int i : bounded) {
    const Eigen::Vector3d h = WorldHalfExtents(primitives_[i]).array() + 1e-6;
    bounds_lo_[i] = primitives_[i].centre_W - h;
    bounds_hi_[i] = primitives_[i].centre_W + h;
  }
  if (bounded.empty()) return;
  // Pad so that faces on the boundary are inside a cell.
  lo.array() -= 1e-6;
  hi.array() += 1e-6;
  grid_min_ = lo.head<2>();
  z_min_ = lo.z();
  z_max_ = hi.z();
  grid_nx_ = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / grid_cell_m_)));
  grid_ny_ = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / grid_cell_m_)));
  const int cells = grid_nx_ * grid_ny_;
  std::vector<std::vector<uint32_t>> items(cells);
  cell_z_max_.assign(cells, -std::numeric_limits<float>::infinity());
  for (int i : bounded) {
    const Eigen::Vector3d h = WorldHalfExtents(primitives_[i]);
    const Eigen::Vector3d a = primitives_[i].centre_W - h, b = primitives_[i].centre_W + h;
    // Long thin primitives (the road, kerbs, pavements) would be tested again in every cell a
    // ray crosses: test them once per ray instead.
    if ((b.x() - a.x()) * (b.y() - a.y()) > kWideFootprintM2) {
      unbounded_.push_back(i);
      continue;
    }
    const int x0 =
        std::clamp(static_cast<int>((a.x() - grid_min_.x()) / grid_cell_m_), 0, grid_nx_ - 1);
    const int x1 =
        std::clamp(static_cast<int>((b.x() - grid_min_.x()) / grid_cell_m_), 0, grid_nx_ - 1);
    const int y0 =
        std::clamp(static_cast<int>((a.y() - grid_min_.y()) / grid_cell_m_), 0, grid_ny_ - 1);
    const int y1 =
        std::clamp(static_cast<int>((b.y() - grid_min_.y()) / grid_cell_m_), 0, grid_ny_ - 1);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        items[y * grid_nx_ + x].push_back(static_cast<uint32_t>(i));
        cell_z_max_[y * grid_nx_ + x] =
            std::max(cell_z_max_[y * grid_nx_ + x], static_cast<float>(b.z() + 1e-6));
      }
    }
  }
  cell_begin_.assign(cells + 1, 0);
  for (int c = 0; c < cells; ++c) {
    cell_begin_[c + 1] = cell_begin_[c] + static_cast<uint32_t>(items[c].size());
  }
  cell_items_.reserve(cell_begin_[cells]);
  for (const auto& list : items) cell_items_.insert(cell_items_.end(), list.begin(), list.end());
}

bool World::IntersectPrimitive(int index, const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W,
                               const Eigen::Vector3d& inv_d_W, double t_min, RayHit* best) const {
  const Primitive& prim = primitives_[index];
  const Eigen::Matrix3d& R_P_W = R_P_W_[index];
  bool hit = false;
  switch (prim.shape) {
    case Shape::kSphere:
      hit = IntersectSphere(prim, R_P_W, o_W, d_W, t_min, best);
      break;
    case Shape::kBox:
      hit = IntersectBox(prim, R_P_W, axis_aligned_[index] != 0, o_W, d_W, inv_d_W, t_min, best);
      break;
    case Shape::kCylinder:
      hit = IntersectCylinder(prim, R_P_W, o_W, d_W, t_min, best);
      break;
    case Shape::kQuad:
    case Shape::kPlane:
      hit = IntersectFlat(prim, R_P_W, o_W, d_W, t_min, best);
      break;
  }
  if (hit) best->primitive = index;
  return hit;
}

void World::BeginCast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min,
                      int hint, Eigen::Vector3d* inv_d, RayHit* best) const {
  for (int k = 0; k < 3; ++k) (*inv_d)[k] = d_W[k] == 0 ? kInf : 1.0 / d_W[k];
  if (hint >= 0 && hint < static_cast<int>(primitives_.size())) {
    IntersectPrimitive(hint, o_W, d_W, *inv_d, t_min, best);
  }
}

RayHit World::Cast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double t_min,
                   double t_max, int hint) const {
  RayHit best;
  best.t = t_max;
  Eigen::Vector3d inv_d;
  BeginCast(o_W, d_W, t_min, hint, &inv_d, &best);
  for (int i : unbounded_) IntersectPrimitive(i, o_W, d_W, inv_d, t_min, &best);
  if (grid_nx_ == 0) return best;

  // Clip the ray to the grid's box (xy) and the z range of all bounded primitives.
  double t0 = std::max(t_min, 0.0), t1 = best.t;
  const double lo[3] = {grid_min_.x(), grid_min_.y(), z_min_};
  const double hi[3] = {grid_min_.x() + grid_nx_ * grid_cell_m_,
                        grid_min_.y() + grid_ny_ * grid_cell_m_, z_max_};
  for (int k = 0; k < 3; ++k) {
    if (d_W[k] == 0) {
      if (o_W[k] < lo[k] || o_W[k] > hi[k]) return best;
      continue;
    }
    double a = (lo[k] - o_W[k]) * inv_d[k], b = (hi[k] - o_W[k]) * inv_d[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  if (t0 > t1) return best;

  // 2D digital differential analyser over the cells the ray's xy projection crosses.
  const Eigen::Vector3d start = o_W + t0 * d_W;
  const double inv_cell = 1.0 / grid_cell_m_;
  int ix = std::clamp(static_cast<int>((start.x() - grid_min_.x()) * inv_cell), 0, grid_nx_ - 1);
  int iy = std::clamp(static_cast<int>((start.y() - grid_min_.y()) * inv_cell), 0, grid_ny_ - 1);
  const int step_x = d_W.x() > 0 ? 1 : -1, step_y = d_W.y() > 0 ? 1 : -1;
  auto next_boundary = [&](int i, int step, double origin, double dir, double inv, double g0) {
    if (dir == 0) return kInf;
    return (g0 + (i + (step > 0 ? 1 : 0)) * grid_cell_m_ - origin) * inv;
  };
  double next_x = next_boundary(ix, step_x, o_W.x(), d_W.x(), inv_d.x(), grid_min_.x());
  double next_y = next_boundary(iy, step_y, o_W.y(), d_W.y(), inv_d.y(), grid_min_.y());
  const double delta_x = d_W.x() == 0 ? kInf : grid_cell_m_ * std::abs(inv_d.x());
  const double delta_y = d_W.y() == 0 ? kInf : grid_cell_m_ * std::abs(inv_d.y());
  // Slab test of a primitive's bounds against the ray's current interval (t_min, best.t).
  const auto may_hit = [&](uint32_t i) {
    double near = t_min, far = best.t;
    for (int k = 0; k < 3; ++k) {
      if (d_W[k] == 0) {
        if (o_W[k] < bounds_lo_[i][k] || o_W[k] > bounds_hi_[i][k]) return false;
        continue;
      }
      double a = (bounds_lo_[i][k] - o_W[k]) * inv_d[k], b = (bounds_hi_[i][k] - o_W[k]) * inv_d[k];
      if (a > b) std::swap(a, b);
      near = std::max(near, a);
      far = std::min(far, b);
    }
    return near <= far;
  };
  double t_enter = t0;
  while (true) {
    const double t_exit = std::min({next_x, next_y, t1});
    const int cell = iy * grid_nx_ + ix;
    const double z_low = std::min(o_W.z() + t_enter * d_W.z(), o_W.z() + t_exit * d_W.z());
    if (z_low <= cell_z_max_[cell]) {
      for (uint32_t k = cell_begin_[cell]; k < cell_begin_[cell + 1]; ++k) {
        const auto i = static_cast<int>(cell_items_[k]);
        if (i != hint && may_hit(i)) IntersectPrimitive(i, o_W, d_W, inv_d, t_min, &best);
      }
    }
    if (best.t <= t_exit || t_exit >= t1) break;
    if (next_x < next_y) {
      ix += step_x;
      if (ix < 0 || ix >= grid_nx_) break;
      t_enter = next_x;
      next_x += delta_x;
    } else {
      iy += step_y;
      if (iy < 0 || iy >= grid_ny_) break;
      t_enter = next_y;
      next_y += delta_y;
    }
  }
  return best;
}

// Culling for the rays of one view: every ray starts at the camera centre and the ray parameter
// of a hit is its depth, so a primitive's world box, projected into the image, bounds the pixels
// whose rays may hit it, and its nearest corner bounds the depth of those hits. Per 16 × 16 tile
// the candidates are sorted by that depth, so that a ray stops at the first candidate beyond its
// nearest hit so far. This replaces the grid walk of Cast for primary rays; it only skips
// primitives that cannot give a nearer hit, so hits are the same as Cast's.
struct World::ViewCulling {
  using Candidate = CullCandidate;
  static constexpr int kTile = kCullTile;
  int tiles_x = 0;
  std::vector<int> always;           // planes: tested on every ray
  std::vector<uint32_t> tile_begin;  // tiles + 1 offsets into items
  std::vector<Candidate> items;      // per tile, by z_near
};

World::ViewCulling World::CullForView(const PinholeCamera& camera,
                                      const Eigen::Isometry3d& T_W_C) const {
  ViewCulling out;
  out.tiles_x = (camera.width + kCullTile - 1) / kCullTile;
  const int tiles_y = (camera.height + kCullTile - 1) / kCullTile;
  const Eigen::Matrix3d R_C_W = T_W_C.linear().transpose();
  const Eigen::Vector3d o_W = T_W_C.translation();
  std::vector<CullCandidate> visible;
  std::vector<std::vector<Eigen::Vector2d>> hulls;  // parallel to visible
  for (size_t i = 0; i < primitives_.size(); ++i) {
    if (primitives_[i].shape == Shape::kPlane) {
      out.always.push_back(static_cast<int>(i));
      continue;
    }
    const BoxProjection projection = ProjectBox(bounds_lo_[i], bounds_hi_[i], R_C_W, o_W, camera);
    if (projection.count == 0) continue;  // wholly behind the camera
    CullCandidate candidate;
    if (!CoveredPixels(projection, camera, &candidate)) continue;
    candidate.z_near = projection.z_lo;
    candidate.index = static_cast<int>(i);
    visible.push_back(candidate);
    hulls.push_back(ConvexHull(projection));
  }
  BinIntoTiles(visible, hulls, camera, out.tiles_x, tiles_y, &out.tile_begin, &out.items);
  return out;
}

RayHit World::CastPrimary(const ViewCulling& culling, int u, int v, const Eigen::Vector3d& o_W,
                          const Eigen::Vector3d& d_W, double t_min, int hint) const {
  RayHit best;
  best.t = kInf;
  Eigen::Vector3d inv_d;
  BeginCast(o_W, d_W, t_min, hint, &inv_d, &best);
  for (const int i : culling.always) IntersectPrimitive(i, o_W, d_W, inv_d, t_min, &best);
  constexpr int kTile = ViewCulling::kTile;
  const int tile = (v / kTile) * culling.tiles_x + u / kTile;
  for (uint32_t k = culling.tile_begin[tile]; k < culling.tile_begin[tile + 1]; ++k) {
    const ViewCulling::Candidate& c = culling.items[k];
    if (c.z_near >= best.t) break;  // this and all later candidates lie beyond the hit
    if (c.index == hint || u < c.u0 || u > c.u1 || v < c.v0 || v > c.v1) continue;
    IntersectPrimitive(c.index, o_W, d_W, inv_d, t_min, &best);
  }
  return best;
}

SurfaceSample World::Sky(const Eigen::Vector3d& d_W) const {
  const Eigen::Vector3d d = d_W.normalized();
  const float elevation = static_cast<float>(std::max(0.0, d.z()));
  const float f = std::min(1.0f, elevation * 2.2f);
  Eigen::Vector3f c;
  for (int k = 0; k < 3; ++k) {
    c[k] = lighting_.horizon_bgr[k] + (lighting_.zenith_bgr[k] - lighting_.horizon_bgr[k]) * f;
  }
  // Clouds on a virtual plane above: soft white blotches, thinning towards the horizon.
  if (d.z() > 0.02) {
    const float x = static_cast<float>(d.x() / d.z()), y = static_cast<float>(d.y() / d.z());
    const float n =
        0.6f * ValueNoise2(x * 1.2f, y * 1.2f, 77) + 0.4f * ValueNoise2(x * 4.f, y * 4.f, 78);
    const float cloud = std::clamp((n - 0.45f) * 3.0f, 0.0f, 1.0f) * std::min(1.0f, elevation * 6);
    c += (Eigen::Vector3f(245, 245, 245) - c) * (0.8f * cloud);
  }
  SurfaceSample out;
  out.ir = 0.12f;
  const double angle = std::acos(std::clamp(d.dot(lighting_.to_sun_W), -1.0, 1.0));
  if (angle < lighting_.sun_radius_rad) {
    c = Eigen::Vector3f(255, 255, 255);
    out.ir = 4.0f;  // saturates the IR sensor: a distractor for the laser tracker
  } else {
    const float halo =
        static_cast<float>(std::exp(-std::pow(angle / (4 * lighting_.sun_radius_rad), 2)));
    c += (Eigen::Vector3f(255, 255, 255) - c) * halo;
    out.ir += 1.2f * halo;
  }
  out.colour_bgr = ToBgr(c);
  return out;
}

SurfaceSample World::Shade(const RayHit& hit, const Eigen::Vector3d& d_W) const {
  if (!hit.hit()) return Sky(d_W);
  const Primitive& prim = primitives_[hit.primitive];
  const Material& m = materials_[prim.material];
  TexturePoint x;
  x.salt = static_cast<uint32_t>(hit.primitive) * 8u + static_cast<uint32_t>(hit.face);
  x.p_P = hit.p_P.cast<float>();
  const Eigen::Vector3d& p = hit.p_P;
  const Eigen::Vector3d& h = prim.half_extents;
  switch (prim.shape) {
    case Shape::kBox: {
      const int axis = hit.face / 2;
      if (axis == 0) {
        x.s = float(p.y() + h.y()), x.t = float(p.z() + h.z());
        x.face_width = float(2 * h.y()), x.face_height = float(2 * h.z());
        x.vertical = true;
      } else if (axis == 1) {
        x.s = float(p.x() + h.x()), x.t = float(p.z() + h.z());
        x.face_width = float(2 * h.x()), x.face_height = float(2 * h.z());
        x.vertical = true;
      } else {
        x.s = float(p.x() + h.x()), x.t = float(p.y() + h.y());
        x.face_width = float(2 * h.x()), x.face_height = float(2 * h.y());
      }
      break;
    }
    case Shape::kCylinder:
      if (hit.face == 0) {
        x.s = float((std::atan2(p.y(), p.x()) + std::numbers::pi) * h.x());
        x.t = float(p.z() + h.z());
        x.face_width = float(2 * std::numbers::pi * h.x()), x.face_height = float(2 * h.z());
      } else {
        x.s = float(p.x() + h.x()), x.t = float(p.y() + h.x());
        x.face_width = x.face_height = float(2 * h.x());
      }
      break;
    case Shape::kSphere:
      x.s = float((std::atan2(p.y(), p.x()) + std::numbers::pi) * h.x());
      x.t = float(p.z() + h.x());
      break;
    case Shape::kQuad:
      x.s = float(p.x() + h.x()), x.t = float(p.y() + h.y());
      x.face_width = float(2 * h.x()), x.face_height = float(2 * h.y());
      break;
    case Shape::kPlane:
      x.s = float(p.x()), x.t = float(p.y());
      break;
  }
  const Eigen::Vector3f albedo = MaterialAlbedo(m, x);
  const Eigen::Vector3d n_W = prim.R_W_P * hit.normal_P;
  const double sun = std::max(0.0, n_W.dot(lighting_.to_sun_W));
  const double sky = 0.8 + 0.2 * n_W.z();
  const Eigen::Vector3f light =
      (lighting_.ambient_bgr * sky + lighting_.sun_bgr * sun).cast<float>() * m.exposure;
  SurfaceSample out;
  out.colour_bgr = ToBgr(albedo.cwiseProduct(light));
  // IR: luminance of the albedo under the same light, dimmer than visible light (filter), plus
  // self-emission and a glint where the sun reflects towards the viewer.
  const float luminance = (0.11f * albedo.x() + 0.59f * albedo.y() + 0.30f * albedo.z()) / 255.0f;
  out.ir = 0.42f * luminance * light.mean() + m.ir_emission;
  if (m.gloss > 0 && sun > 0) {
    const Eigen::Vector3d reflected = 2 * n_W.dot(lighting_.to_sun_W) * n_W - lighting_.to_sun_W;
    const double cosine = std::max(0.0, -reflected.dot(d_W.normalized()));
    out.ir += m.gloss * static_cast<float>(std::pow(cosine, 60.0));
  }
  out.hard_mask = m.hard_mask;
  return out;
}

ViewRender World::Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                         RenderParts parts) const {
  ViewRender out;
  const int width = camera.width, height = camera.height;
  CreateImage(height, width, CV_32FC1, &out.depth_m);
  CreateImage(height, width, CV_8UC1, &out.class_id);
  CreateImage(height, width, CV_16UC1, &out.surface_id);
  CreateImage(height, width, CV_8UC1, &out.hard_mask);
  if (parts.colour) CreateImage(height, width, CV_8UC3, &out.colour_bgr);
  if (parts.ir) CreateImage(height, width, CV_32FC1, &out.ir);
  const Eigen::Matrix3d R_W_C = T_W_C.linear();
  const Eigen::Vector3d o_W = T_W_C.translation();
  std::vector<double> x_of_column(width);
  for (int u = 0; u < width; ++u) x_of_column[u] = (u - camera.cx) / camera.fx;
  const ViewCulling culling = CullForView(camera, T_W_C);

  auto render_rows = [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      const double y = (v - camera.cy) / camera.fy;
      float* depth_row = out.depth_m.ptr<float>(v);
      uchar* class_row = out.class_id.ptr<uchar>(v);
      uint16_t* surface_row = out.surface_id.ptr<uint16_t>(v);
      uchar* mask_row = out.hard_mask.ptr<uchar>(v);
      cv::Vec3b* colour_row = parts.colour ? out.colour_bgr.ptr<cv::Vec3b>(v) : nullptr;
      float* ir_row = parts.ir ? out.ir.ptr<float>(v) : nullptr;
      int hint = -1;
      for (int u = 0; u < width; ++u) {
        // d_C = ((u − cx)/fx, (v − cy)/fy, 1): the ray parameter at a hit is the depth.
        const Eigen::Vector3d d_W = R_W_C * Eigen::Vector3d(x_of_column[u], y, 1.0);
        const RayHit hit = CastPrimary(culling, u, v, o_W, d_W, 1e-9, hint);
        hint = hit.primitive;
        if (hit.hit()) {
          const Primitive& prim = primitives_[hit.primitive];
          depth_row[u] = static_cast<float>(hit.t);
          class_row[u] = prim.class_id;
          surface_row[u] = static_cast<uint16_t>(hit.primitive + 1);
        } else {
          depth_row[u] = 0.0f;
          class_row[u] = background_class_;
          surface_row[u] = 0;
        }
        if (!parts.colour && !parts.ir) {
          mask_row[u] = hit.hit() ? materials_[primitives_[hit.primitive].material].hard_mask : 0;
          continue;
        }
        const SurfaceSample sample = Shade(hit, d_W);
        mask_row[u] = sample.hard_mask;
        if (colour_row) colour_row[u] = sample.colour_bgr;
        if (ir_row) ir_row[u] = sample.ir;
      }
    }
  };
  ParallelFor(cv::Range(0, height), render_rows, std::max(1.0, height / 16.0));
  return out;
}

std::string World::ClassName(uint8_t id) const {
  const int index = class_index_[id];
  return index < 0 ? "unknown " + std::to_string(id) : classes_[index].name;
}

cv::Mat World::ColouriseClasses(const cv::Mat& class_id) const {
  CV_Assert(class_id.type() == CV_8UC1);
  cv::Mat lut(1, 256, CV_8UC3, cv::Scalar(255, 0, 255));
  for (const ClassInfo& c : classes_) lut.at<cv::Vec3b>(0, c.id) = c.colour_bgr;
  cv::Mat out(class_id.size(), CV_8UC3);
  for (int v = 0; v < class_id.rows; ++v) {
    const uchar* in = class_id.ptr<uchar>(v);
    cv::Vec3b* o = out.ptr<cv::Vec3b>(v);
    for (int u = 0; u < class_id.cols; ++u) o[u] = lut.at<cv::Vec3b>(0, in[u]);
  }
  return out;
}

}  // namespace paintbrush::client::sim
