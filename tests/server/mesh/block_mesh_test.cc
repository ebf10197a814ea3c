// Mesh blocks against exact truth: an analytic sphere's samples, a plane fused into the real
// map, Draco round trips within the quantisation, and corrupt blocks refused and counted.
#include "server/mesh/block_mesh.h"

#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <tuple>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "server/map/tsdf_map.h"
#include "server/mesh/draco_block.h"
#include "server/mesh/merged_mesh.h"
#include "server/mesh/mesh_streamer.h"
#include "tests/server/map/fused_plane.h"

namespace paintbrush::mesh {
namespace {

constexpr double kVoxel = 0.04;
constexpr int kBlockVoxels = 32;

// Samples of a sphere's signed distance (positive outside), clamped like a TSDF, coloured by
// height and labelled class 2 above its centre and 1 below.
map::BlockSamples SphereSamples(const Eigen::Vector3i& block, const Eigen::Vector3d& centre_W,
                                double radius_m) {
  map::BlockSamples s;
  s.block = block;
  s.block_voxels = kBlockVoxels;
  s.voxel_size_m = kVoxel;
  s.map_version = 7;
  const int dim = s.dim();
  const size_t count = static_cast<size_t>(dim) * dim * dim;
  s.sdf_m.assign(count, 0);
  s.weight.assign(count, 0);
  s.colour.assign(count, 0);
  s.class_id.assign(count, 0);
  const Eigen::Vector3i first = s.first_sample();
  for (int x = 0; x < dim; ++x) {
    for (int y = 0; y < dim; ++y) {
      for (int z = 0; z < dim; ++z) {
        const Eigen::Vector3d p = (first + Eigen::Vector3i(x, y, z)).cast<double>() * kVoxel;
        const double d = (p - centre_W).norm() - radius_m;
        const size_t i = s.Index(x, y, z);
        s.sdf_m[i] = static_cast<float>(std::clamp(d, -0.14, 0.14));
        s.weight[i] = 4;
        s.colour[i] = (static_cast<int>(100 + 100 * (p.z() > centre_W.z())) << 16) | (50 << 8) | 25;
        s.class_id[i] = p.z() > centre_W.z() ? 2 : 1;
        ++s.observed;
      }
    }
  }
  return s;
}

// Largest per-axis distance from each vertex of `a` to the nearest vertex of `b` with the same
// colour and class (infinity when one has no match).
double MaxNearestDistance(const BlockMesh& a, const BlockMesh& b) {
  double worst = 0;
  for (size_t i = 0; i < a.vertex_count(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < b.vertex_count(); ++j) {
      if (a.rgb[i] != b.rgb[j] || a.class_id[i] != b.class_id[j]) continue;
      best = std::min(
          best, static_cast<double>((a.positions_W[i] - b.positions_W[j]).cwiseAbs().maxCoeff()));
    }
    worst = std::max(worst, best);
  }
  return worst;
}

TEST(BlockMesh, SphereVerticesLieOnTheSurfaceAndFacesPointOut) {
  const Eigen::Vector3d centre(0.64, 0.64, 0.64);  // the middle of block (0, 0, 0)
  const double radius = 0.4;
  const BlockMesh mesh = MeshBlock(SphereSamples({0, 0, 0}, centre, radius), {});
  ASSERT_GT(mesh.face_count(), 1000u);
  for (const Eigen::Vector3f& p : mesh.positions_W) {
    EXPECT_NEAR((p.cast<double>() - centre).norm(), radius, 0.25 * kVoxel);
  }
  // Every face with an area faces out. Where the sphere passes (almost) through a sample, cells
  // share (almost) one vertex position and a face has no area to speak of: its normal is rounding
  // noise, which differs between instruction sets.
  size_t outward = 0, flat = 0;
  const float kFlatArea = 1e-3f * static_cast<float>(kVoxel * kVoxel);
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3f& a = mesh.positions_W[f[0]];
    const Eigen::Vector3f n = (mesh.positions_W[f[1]] - a).cross(mesh.positions_W[f[2]] - a);
    if (n.norm() < kFlatArea) {
      ++flat;
      continue;
    }
    outward += n.normalized().dot((a - centre.cast<float>()).normalized()) > 0.5f;
  }
  EXPECT_LT(flat, mesh.face_count() / 100);
  EXPECT_EQ(outward + flat, mesh.face_count());
  // A closed surface: every edge is shared by exactly two faces.
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      ++edges[std::minmax(f[k], f[(k + 1) % 3])];
    }
  }
  for (const auto& [edge, uses] : edges) ASSERT_EQ(uses, 2);
  // Class and colour come from the corner nearest the surface: away from the equator, its side's.
  for (size_t i = 0; i < mesh.vertex_count(); ++i) {
    const double dz = mesh.positions_W[i].z() - centre.z();
    if (std::abs(dz) < kVoxel) continue;
    EXPECT_EQ(mesh.class_id[i], dz > 0 ? 2 : 1);
    EXPECT_EQ(mesh.rgb[i][0], dz > 0 ? 200 : 100);
  }
}

TEST(BlockMesh, UnobservedSamplesCarryNoSurface) {
  map::BlockSamples s = SphereSamples({0, 0, 0}, Eigen::Vector3d(0.64, 0.64, 0.64), 0.4);
  std::fill(s.weight.begin(), s.weight.end(), 0.5f);  // below min_weight 1
  EXPECT_TRUE(MeshBlock(s, {}).empty());
}

TEST(DracoBlock, RoundTripKeepsVerticesWithinTheQuantisation) {
  const Eigen::Vector3i block(-2, 1, 3);
  const Eigen::Vector3d centre =
      (block * kBlockVoxels).cast<double>() * kVoxel + Eigen::Vector3d::Constant(0.6);
  const map::BlockSamples samples = SphereSamples(block, centre, 0.45);
  const BlockMesh mesh = MeshBlock(samples, {});
  ASSERT_FALSE(mesh.empty());
  const DracoOptions options;
  const BlockBounds bounds = BoundsOfBlock(block, kBlockVoxels, kVoxel);
  Result<std::string> bytes = EncodeBlockMesh(mesh, bounds, kVoxel, options);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  Result<BlockMesh> decoded = DecodeBlockMesh(*bytes, bounds, 0.5 * kVoxel);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_EQ(decoded->face_count(), mesh.face_count());
  const double bound = QuantisationStepM(kVoxel, options) / 2 + 1e-6;
  EXPECT_LE(bound, 0.25 * kVoxel);
  EXPECT_LE(MaxNearestDistance(*decoded, mesh), bound);
  EXPECT_LE(MaxNearestDistance(mesh, *decoded), bound);
  // Compressed well below the raw PLY.
  EXPECT_LT(bytes->size() * 4, RawPlyBytes(mesh));
}

// Colour kept at fewer bits: every channel within half a level of the original, on one of the
// 2^bits levels, and the block smaller than with every bit kept.
TEST(DracoBlock, FewerColourBitsKeepColoursWithinHalfALevel) {
  const Eigen::Vector3i block(1, 0, -1);
  const Eigen::Vector3d centre =
      (block * kBlockVoxels).cast<double>() * kVoxel + Eigen::Vector3d::Constant(0.6);
  map::BlockSamples samples = SphereSamples(block, centre, 0.45);
  for (size_t i = 0; i < samples.colour.size(); ++i) {  // a colour per sample, all levels
    const auto c = static_cast<int32_t>((i * 2654435761u) & 0xffffff);
    samples.colour[i] = c;
  }
  const BlockMesh mesh = MeshBlock(samples, {});
  ASSERT_FALSE(mesh.empty());
  const BlockBounds bounds = BoundsOfBlock(block, kBlockVoxels, kVoxel);
  DracoOptions all_bits;
  DracoOptions five_bits;
  five_bits.colour_bits = 5;
  Result<std::string> full = EncodeBlockMesh(mesh, bounds, kVoxel, all_bits);
  Result<std::string> fewer = EncodeBlockMesh(mesh, bounds, kVoxel, five_bits);
  ASSERT_TRUE(full.ok() && fewer.ok());
  Result<BlockMesh> decoded = DecodeBlockMesh(*fewer, bounds, 0.5 * kVoxel);
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  ASSERT_EQ(decoded->vertex_count(), mesh.vertex_count());
  // Draco may reorder vertices: match each decoded vertex to the original at its position.
  for (size_t i = 0; i < decoded->vertex_count(); ++i) {
    size_t nearest = 0;
    for (size_t j = 1; j < mesh.vertex_count(); ++j) {
      if ((mesh.positions_W[j] - decoded->positions_W[i]).squaredNorm() <
          (mesh.positions_W[nearest] - decoded->positions_W[i]).squaredNorm())
        nearest = j;
    }
    for (int c = 0; c < 3; ++c) {
      const int got = decoded->rgb[i][c], was = mesh.rgb[nearest][c];
      EXPECT_LE(std::abs(got - was), 4) << i << " channel " << c;
      EXPECT_TRUE(got % 8 == 0 || got == 255) << got;
    }
  }
  EXPECT_LT(fewer->size(), full->size());
}

TEST(DracoBlock, CoarseLevelStaysInsideItsBlock) {
  const map::BlockSamples samples =
      SphereSamples({0, 0, 0}, Eigen::Vector3d(0.64, 0.64, 0.64), 0.4);
  Result<EncodedBlock> coarse = EncodeBlock(samples, 1, {}, {});
  Result<EncodedBlock> full = EncodeBlock(samples, 0, {}, {});
  ASSERT_TRUE(coarse.ok() && full.ok());
  EXPECT_LT(coarse->face_count * 2, full->face_count);
  EXPECT_LT(coarse->draco.size(), full->draco.size());
  MergedMesh merged;
  ASSERT_TRUE(merged.Apply(*coarse).ok());
  for (const Eigen::Vector3f& p : merged.blocks().begin()->second.mesh.positions_W) {
    EXPECT_NEAR((p.cast<double>() - Eigen::Vector3d::Constant(0.64)).norm(), 0.4, 0.5 * 2 * kVoxel);
  }
}

TEST(MergedMesh, CorruptBlocksAreRefusedAndCounted) {
  const map::BlockSamples samples =
      SphereSamples({0, 0, 0}, Eigen::Vector3d(0.64, 0.64, 0.64), 0.4);
  Result<EncodedBlock> good = EncodeBlock(samples, 0, {}, {});
  ASSERT_TRUE(good.ok());
  MergedMesh merged;
  ASSERT_TRUE(merged.Apply(*good).ok());
  const size_t faces = merged.Combined().face_count();
  EXPECT_EQ(faces, good->face_count);

  std::vector<EncodedBlock> bad(6, *good);
  bad[0].draco.resize(bad[0].draco.size() / 2);                                  // truncated
  for (size_t i = 16; i < bad[1].draco.size(); i += 7) bad[1].draco[i] ^= 0x5a;  // bit rot
  bad[2].draco = std::string(200, '\x7f');                                       // not Draco
  bad[3].block = Eigen::Vector3i(5, 0, 0);  // vertices outside the block it claims
  bad[4].block_voxels = 12;                 // not a multiple of the leaf
  bad[5].voxel_size_m = std::numeric_limits<double>::quiet_NaN();
  for (EncodedBlock& b : bad) {
    b.map_version = good->map_version + 1;
    const Status s = merged.Apply(b);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
  }
  EXPECT_EQ(merged.refused(), bad.size());
  EXPECT_EQ(merged.blocks().size(), 1u);
  EXPECT_EQ(merged.Combined().face_count(), faces);  // the good block is untouched
}

TEST(MergedMesh, NewerVersionsReplaceAndEmptyBlocksRemove) {
  const map::BlockSamples samples =
      SphereSamples({0, 0, 0}, Eigen::Vector3d(0.64, 0.64, 0.64), 0.4);
  Result<EncodedBlock> block = EncodeBlock(samples, 0, {}, {});
  ASSERT_TRUE(block.ok());
  MergedMesh merged;
  ASSERT_TRUE(merged.Apply(*block).ok());
  EncodedBlock older = *block;
  older.map_version -= 1;
  older.draco.clear();
  ASSERT_TRUE(merged.Apply(older).ok());
  EXPECT_EQ(merged.stale(), 1u);
  EXPECT_EQ(merged.blocks().size(), 1u);
  EncodedBlock gone = older;
  gone.map_version = block->map_version + 1;
  ASSERT_TRUE(merged.Apply(gone).ok());
  EXPECT_TRUE(merged.blocks().empty());
}

// The real map: a plane fused by TsdfMap, sampled block by block, meshed; the union of the
// blocks' meshes lies on the plane and its seams join (an edge inside the union's footprint is
// shared by two faces).
TEST(BlockMesh, FusedPlaneMeshesOnThePlaneAcrossBlocks) {
  map::testing::FusedPlane plane;
  std::set<std::tuple<int, int, int>> blocks;
  for (const Eigen::Vector3i& leaf : plane.map.TakeDirtyLeaves()) {
    const Eigen::Vector3i b = map::BlockOfVoxel(leaf, kBlockVoxels);
    blocks.insert({b.x(), b.y(), b.z()});
  }
  ASSERT_GT(blocks.size(), 4u);
  MergedMesh merged;
  size_t meshed = 0;
  for (const auto& [x, y, z] : blocks) {
    const map::BlockSamples s = plane.map.SampleBlock({x, y, z}, kBlockVoxels);
    Result<EncodedBlock> encoded = EncodeBlock(s, 0, {}, {});
    ASSERT_TRUE(encoded.ok());
    if (encoded->draco.empty()) continue;
    ++meshed;
    ASSERT_TRUE(merged.Apply(*encoded).ok());
    for (const Eigen::Vector3f& p : MeshBlock(s, {}).positions_W) {
      EXPECT_NEAR(plane.n.dot(p.cast<double>()), plane.offset, 0.25 * kVoxel);
    }
  }
  EXPECT_GT(meshed, 4u);
  // Seam vertices of neighbouring blocks coincide after decoding: count positions shared by
  // vertices of two blocks.
  std::map<std::tuple<int64_t, int64_t, int64_t>, std::set<std::tuple<int, int, int>>> owners;
  for (const auto& [key, block] : merged.blocks()) {
    for (const Eigen::Vector3f& p : block.mesh.positions_W) {
      const Eigen::Vector3f q = p / static_cast<float>(kVoxel) * 1024.0f;
      owners[{std::lround(q.x()), std::lround(q.y()), std::lround(q.z())}].insert(
          {key.x(), key.y(), key.z()});
    }
  }
  size_t shared = 0;
  for (const auto& [p, who] : owners) shared += who.size() > 1;
  EXPECT_GT(shared, 20u);
}

}  // namespace
}  // namespace paintbrush::mesh
