// Internal to server/map/raycast: the surface bricks (4^3 voxels that hold the surface, kept per
// leaf by Fuse) that the camera can see, the input of the depth bounds (bounds.h). Reads the
// OpenVDB tree, so it is included only by the raycaster's one OpenVDB translation unit
// (task_graph.cc), whose internal definitions these are (an unnamed namespace, as in march.h).
#pragma once

#include <unordered_map>
#include <vector>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "server/map/raycast/bounds.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map::raycast {
namespace {  // see the header comment

// Whether any of an OpenVDB node's voxels may be in view.
bool NodeVisible(const BoxProjector& projector, const openvdb::CoordBBox& box) {
  return projector.Visible(
      Eigen::Vector3f(box.min().x(), box.min().y(), box.min().z()).array() - 0.5f,
      Eigen::Vector3f(box.max().x(), box.max().y(), box.max().z()).array() + 0.5f);
}

// The surface bricks of one leaf that the camera can see, appended to `bricks`.
void LeafBricksInView(const openvdb::Coord& origin, const SurfaceBricks& surface,
                      const BoxProjector& projector, std::vector<BrickInView>* bricks) {
  for (int bit = 0; bit < 8; ++bit) {
    if (!(surface.mask & (1 << bit))) continue;
    const openvdb::CoordBBox box = surface.BoxOf(origin, bit);
    BrickInView brick;
    for (int a = 0; a < 3; ++a) {
      brick.lo[a] = static_cast<float>(box.min()[a]) - 0.5f;
      brick.hi[a] = static_cast<float>(box.max()[a]) + 0.5f;
    }
    float z_far;
    if (projector.Project(brick.lo, brick.hi, &brick.u0, &brick.v0, &brick.u1, &brick.v1, &z_far)) {
      brick.pad = projector.BlockPad(z_far);
      bricks->push_back(brick);
    }
  }
}

// The surface bricks of the grid that the camera can see, gathered in parallel over the visible
// internal nodes of 128^3 voxels (in tree order, whatever the threads).
std::vector<BrickInView> SurfaceBricksInView(
    const TsdfGrid& grid, const std::unordered_map<uint64_t, SurfaceBricks>& surface_bricks,
    const BoxProjector& projector, tbb::task_arena& arena) {
  using Node1 = TsdfGrid::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  std::vector<const Node1*> nodes;
  for (auto it2 = grid.tree().root().cbeginChildOn(); it2; ++it2) {
    if (!NodeVisible(projector, it2->getNodeBoundingBox())) continue;
    for (auto it1 = it2->cbeginChildOn(); it1; ++it1) {
      if (NodeVisible(projector, it1->getNodeBoundingBox())) nodes.push_back(&*it1);
    }
  }
  std::vector<std::vector<BrickInView>> per_node(nodes.size());
  arena.execute([&] {
    tbb::parallel_for(size_t{0}, nodes.size(), [&](size_t n) {
      for (auto leaf = nodes[n]->cbeginChildOn(); leaf; ++leaf) {
        const auto found = surface_bricks.find(LeafKey(leaf->origin()));
        if (found != surface_bricks.end()) {
          LeafBricksInView(leaf->origin(), found->second, projector, &per_node[n]);
        }
      }
    });
  });
  size_t total = 0;
  for (const auto& node_bricks : per_node) total += node_bricks.size();
  std::vector<BrickInView> bricks;
  bricks.reserve(total);
  for (const auto& node_bricks : per_node) {
    bricks.insert(bricks.end(), node_bricks.begin(), node_bricks.end());
  }
  return bricks;
}

}  // namespace
}  // namespace paintbrush::map::raycast
