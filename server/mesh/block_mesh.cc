#include "server/mesh/block_mesh.h"

#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include <Eigen/Geometry>

namespace paintbrush::mesh {
namespace {

// Corners of a cell (offsets from its first sample) and its twelve edges as corner pairs.
constexpr int kCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0},
                               {0, 0, 1}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
constexpr int kEdge[12][2] = {{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                              {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};

struct Limits {
  float min_weight;
  float max_jump_m;
};

// A sign change between two observed samples that is a surface, not the clamped band's edge.
bool Crosses(float a, float b, const Limits& limits) {
  return (a < 0) != (b < 0) && std::abs(a - b) <= limits.max_jump_m;
}

// The cells' vertices: -1 where the surface does not cross the cell.
class CellVertices {
 public:
  explicit CellVertices(int cells)
      : cells_(cells), index_(static_cast<size_t>(cells) * cells * cells, -1) {}
  int32_t& at(int x, int y, int z) {
    return index_[(static_cast<size_t>(x) * cells_ + y) * cells_ + z];
  }

 private:
  int cells_;
  std::vector<int32_t> index_;
};

// Places the vertex of cell (x, y, z) at the mean of its edge crossings, with the colour and
// class of the corner nearest the surface that has one. False when the surface misses the cell.
bool AddCellVertex(const map::BlockSamples& s, const Limits& limits, int x, int y, int z,
                   BlockMesh* mesh) {
  float value[8];
  size_t index[8];
  for (int c = 0; c < 8; ++c) {
    index[c] = s.Index(x + kCorner[c][0], y + kCorner[c][1], z + kCorner[c][2]);
    if (!(s.weight[index[c]] >= limits.min_weight)) return false;
    value[c] = s.sdf_m[index[c]];
  }
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();
  int crossings = 0;
  for (const auto& edge : kEdge) {
    const float a = value[edge[0]], b = value[edge[1]];
    if (!Crosses(a, b, limits)) continue;
    const float t = a / (a - b);
    for (int axis = 0; axis < 3; ++axis) {
      sum[axis] += kCorner[edge[0]][axis] + t * (kCorner[edge[1]][axis] - kCorner[edge[0]][axis]);
    }
    ++crossings;
  }
  if (crossings == 0) return false;
  float best_colour = std::numeric_limits<float>::infinity(), best_class = best_colour;
  int32_t colour = 0;
  uint16_t class_id = 0;
  for (int c = 0; c < 8; ++c) {
    const float distance = std::abs(value[c]);
    if (s.colour[index[c]] != 0 && distance < best_colour) {
      best_colour = distance;
      colour = s.colour[index[c]];
    }
    if (s.class_id[index[c]] != 0 && distance < best_class) {
      best_class = distance;
      class_id = s.class_id[index[c]];
    }
  }
  const Eigen::Vector3f first = s.first_sample().cast<float>();
  const Eigen::Vector3f cell(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
  mesh->positions_W.push_back((first + cell + sum / static_cast<float>(crossings)) *
                              static_cast<float>(s.voxel_size_m));
  mesh->rgb.push_back({static_cast<uint8_t>((colour >> 16) & 0xff),
                       static_cast<uint8_t>((colour >> 8) & 0xff),
                       static_cast<uint8_t>(colour & 0xff)});
  mesh->class_id.push_back(class_id);
  return true;
}

// Two triangles of the quad around one crossed edge, wound as given (the caller orders the
// cells so that the quad faces free space), split along the shorter diagonal.
void AddQuad(const std::array<int32_t, 4>& v, BlockMesh* mesh) {
  const auto& p = mesh->positions_W;
  const std::array<uint32_t, 4> q = {static_cast<uint32_t>(v[0]), static_cast<uint32_t>(v[1]),
                                     static_cast<uint32_t>(v[2]), static_cast<uint32_t>(v[3])};
  if ((p[q[0]] - p[q[2]]).squaredNorm() <= (p[q[1]] - p[q[3]]).squaredNorm()) {
    mesh->faces.push_back({q[0], q[1], q[2]});
    mesh->faces.push_back({q[0], q[2], q[3]});
  } else {
    mesh->faces.push_back({q[0], q[1], q[3]});
    mesh->faces.push_back({q[1], q[2], q[3]});
  }
}

// The quads of the crossed edges that start in the block's own voxels (samples 1..block_voxels).
void AddBlockQuads(const map::BlockSamples& s, const Limits& limits, CellVertices* cells,
                   BlockMesh* mesh) {
  const int n = s.block_voxels;
  for (int axis = 0; axis < 3; ++axis) {
    const int b = (axis + 1) % 3, c = (axis + 2) % 3;
    for (int x = 1; x <= n; ++x) {
      for (int y = 1; y <= n; ++y) {
        for (int z = 1; z <= n; ++z) {
          const Eigen::Vector3i p(x, y, z);
          const Eigen::Vector3i q = p + Eigen::Vector3i::Unit(axis);
          const size_t i0 = s.Index(p.x(), p.y(), p.z()), i1 = s.Index(q.x(), q.y(), q.z());
          if (!(s.weight[i0] >= limits.min_weight && s.weight[i1] >= limits.min_weight)) continue;
          if (!Crosses(s.sdf_m[i0], s.sdf_m[i1], limits)) continue;
          const Eigen::Vector3i eb = Eigen::Vector3i::Unit(b), ec = Eigen::Vector3i::Unit(c);
          const Eigen::Vector3i around[4] = {p - eb - ec, p - ec, p, p - eb};
          std::array<int32_t, 4> v;
          bool complete = true;
          for (int k = 0; k < 4 && complete; ++k) {
            v[k] = cells->at(around[k].x(), around[k].y(), around[k].z());
            complete = v[k] >= 0;
          }
          if (!complete) continue;
          // The cells go counter-clockwise around the edge seen from +axis (b × c = axis):
          // kept when free space lies at +axis, reversed when it lies at -axis.
          if (s.sdf_m[i0] >= 0) std::swap(v[1], v[3]);
          AddQuad(v, mesh);
        }
      }
    }
  }
}

}  // namespace

Status MeshingOptions::Validate() const {
  if (!(min_weight >= 0)) return {StatusCode::kInvalidArgument, "mesh min_weight must be >= 0"};
  if (!(max_jump_voxels > 0))
    return {StatusCode::kInvalidArgument, "mesh max_jump_voxels must be > 0"};
  return Status::Ok();
}

namespace {

// Whether the samples observed enough hold both signs: a block in free space (most blocks fusion
// carves) has no surface and is ruled out by this scan before any cell is visited.
bool HasBothSigns(const map::BlockSamples& s, float min_weight) {
  bool negative = false, positive = false;
  for (size_t i = 0; i < s.sdf_m.size(); ++i) {
    if (!(s.weight[i] >= min_weight)) continue;
    (s.sdf_m[i] < 0 ? negative : positive) = true;
    if (negative && positive) return true;
  }
  return false;
}

}  // namespace

BlockMesh MeshBlock(const map::BlockSamples& s, const MeshingOptions& options) {
  BlockMesh mesh;
  if (s.empty()) return mesh;
  const Limits limits{static_cast<float>(options.min_weight),
                      static_cast<float>(options.max_jump_voxels * s.voxel_size_m)};
  if (!HasBothSigns(s, limits.min_weight)) return mesh;
  const int cells = s.dim() - 1;
  CellVertices vertices(cells);
  for (int x = 0; x < cells; ++x) {
    for (int y = 0; y < cells; ++y) {
      for (int z = 0; z < cells; ++z) {
        if (AddCellVertex(s, limits, x, y, z, &mesh)) {
          vertices.at(x, y, z) = static_cast<int32_t>(mesh.positions_W.size() - 1);
        }
      }
    }
  }
  AddBlockQuads(s, limits, &vertices, &mesh);
  return mesh;
}

map::BlockSamples CoarsenSamples(const map::BlockSamples& s, int level) {
  if (level <= 0 || s.empty()) return s;
  const int step = 1 << level;
  map::BlockSamples out;
  out.block = s.block;
  out.block_voxels = s.block_voxels / step;
  out.voxel_size_m = s.voxel_size_m * step;
  out.map_version = s.map_version;
  const int dim = out.dim();
  const size_t count = static_cast<size_t>(dim) * dim * dim;
  out.sdf_m.assign(count, 0.0f);
  out.weight.assign(count, 0.0f);
  out.colour.assign(count, 0);
  out.class_id.assign(count, 0);
  // Coarse sample j lies on fine voxel first_voxel + (j - 1) · step, fine sample 1 + (j - 1) ·
  // step; the coarse low border (j = 0) is not among the fine samples and stays unobserved.
  for (int x = 1; x < dim; ++x) {
    for (int y = 1; y < dim; ++y) {
      for (int z = 1; z < dim; ++z) {
        const size_t from = s.Index(1 + (x - 1) * step, 1 + (y - 1) * step, 1 + (z - 1) * step);
        const size_t to = out.Index(x, y, z);
        out.sdf_m[to] = s.sdf_m[from];
        out.weight[to] = s.weight[from];
        out.colour[to] = s.colour[from];
        out.class_id[to] = s.class_id[from];
        out.observed += s.weight[from] > 0;
      }
    }
  }
  return out;
}

size_t RawPlyBytes(const BlockMesh& mesh) {
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex " +
      std::to_string(mesh.vertex_count()) +
      "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n"
      "property uchar green\nproperty uchar blue\nproperty ushort class\nelement face " +
      std::to_string(mesh.face_count()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  return header.size() + mesh.vertex_count() * (3 * 4 + 3 + 2) + mesh.face_count() * (1 + 3 * 4);
}

}  // namespace paintbrush::mesh
