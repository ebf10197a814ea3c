// Snapshots of the map: blocks copied one at a time under shared access, encoded as block files
// (paging's format, with its leaf checksum) outside any lock, and restored; blocks held out of
// fusion while a journal is replayed; the whole grids exported as one OpenVDB file.
#include <algorithm>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <openvdb/io/File.h>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {

struct TsdfMap::BlockCopy {
  openvdb::GridPtrVec grids;  // the block's part of each grid (labels only when it has some)
  std::string page_bytes;     // or, for a block on disk, its page file as it is
  std::string name;
};

namespace {

// The block's leaves of `grid` (name, class and transform kept).
template <typename GridT>
typename GridT::Ptr CopyBlockLeaves(const GridT& grid, const openvdb::Coord& origin) {
  using Node = typename GridT::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  using Leaf = typename GridT::TreeType::LeafNodeType;
  typename GridT::Ptr out = GridT::create(grid.background());
  out->setName(grid.getName());
  out->setGridClass(grid.getGridClass());
  out->setTransform(grid.transform().copy());
  const Node* node = grid.tree().template probeConstNode<Node>(origin);
  if (node == nullptr) return out;
  for (auto it = node->cbeginChildOn(); it; ++it) out->tree().addLeaf(new Leaf(*it));
  return out;
}

// Moves the leaves of `from` into `to`, replacing any there.
template <typename GridT>
void MoveLeaves(GridT& from, GridT& to) {
  using Leaf = typename GridT::TreeType::LeafNodeType;
  std::vector<Leaf*> leaves;
  from.tree().stealNodes(leaves);
  for (Leaf* leaf : leaves) to.tree().addLeaf(leaf);
}

void Fnv(const void* data, size_t size, uint64_t* h) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) *h = (*h ^ bytes[i]) * 0x100000001b3ull;
}

template <typename GridT>
void HashLeaves(const GridT& grid, uint64_t* h) {
  for (auto it = grid.tree().cbeginLeaf(); it; ++it) {
    Fnv(it->origin().data(), 3 * sizeof(int32_t), h);
    for (int w = 0; w < 8; ++w) {
      const uint64_t word = it->getValueMask().template getWord<uint64_t>(w);
      Fnv(&word, sizeof(word), h);
    }
    Fnv(it->buffer().data(), it->SIZE * sizeof(*it->buffer().data()), h);
  }
}

std::string BlockName(const openvdb::Coord& origin) {
  return "block_" + std::to_string(origin.x()) + "_" + std::to_string(origin.y()) + "_" +
         std::to_string(origin.z()) + ".vdb";
}

}  // namespace

std::vector<uint64_t> TsdfMap::SnapshotBlockKeys() const {
  std::vector<const BlockNode*> nodes;
  grids_->tsdf->tree().getNodes(nodes);
  std::vector<uint64_t> keys;
  for (const BlockNode* node : nodes) {
    if (node->getChildMask().countOn() != 0) keys.push_back(LeafKey(node->origin()));
  }
  for (const auto& [key, block] : grids_->pages.paged) keys.push_back(key);
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

Eigen::Vector3i TsdfMap::SnapshotBlockOrigin(uint64_t block_key) {
  static_assert(kSnapshotBlockVoxels == kBlockDim);
  const openvdb::Coord origin = LeafOriginFromKey(block_key);
  return {origin.x(), origin.y(), origin.z()};
}

std::shared_ptr<const TsdfMap::BlockCopy> TsdfMap::CopyBlockForSnapshot(uint64_t block_key) const {
  const openvdb::Coord origin = LeafOriginFromKey(block_key);
  auto copy = std::make_shared<BlockCopy>();
  copy->name = BlockName(origin);
  if (grids_->pages.paged.count(block_key) != 0) {
    // On disk: its page file is the block file (page files change only with exclusive access).
    std::ifstream in(grids_->pages.dir + "/" + copy->name, std::ios::binary);
    if (!in) return nullptr;
    copy->page_bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return copy;
  }
  TsdfGrid::Ptr tsdf = CopyBlockLeaves(*grids_->tsdf, origin);
  if (tsdf->tree().leafCount() == 0) return nullptr;
  copy->grids = {tsdf, CopyBlockLeaves(*grids_->weight, origin),
                 CopyBlockLeaves(*grids_->colour, origin)};
  if (labels_) {
    LabelGrid::Ptr labels = CopyBlockLeaves(*labels_->grid, origin);
    if (labels->tree().leafCount() != 0) copy->grids.push_back(labels);
  }
  return copy;
}

Result<std::string> TsdfMap::EncodeBlockCopy(const BlockCopy& copy) {
  if (copy.grids.empty()) return copy.page_bytes;
  return EncodeBlockFile(copy.grids, "snapshot block " + copy.name);
}

Status TsdfMap::RestoreBlock(uint64_t block_key, const std::string& bytes,
                             const std::string& name) {
  Result<BlockGrids> block = DecodeBlockFile(bytes, name, LeafOriginFromKey(block_key));
  if (!block.ok()) return block.status();
  const float surface_band = 0.5f * static_cast<float>(options_.truncation_m());
  for (auto it = block->tsdf->tree().cbeginLeaf(); it; ++it) {
    const SurfaceBricks bricks = SurfaceBricksOf(*it, surface_band);
    if (bricks.mask != 0) grids_->surface_bricks[LeafKey(it->origin())] = bricks;
    grids_->dirty_leaves.insert(LeafKey(it->origin()));
  }
  MoveLeaves(*block->tsdf, *grids_->tsdf);
  MoveLeaves(*block->weight, *grids_->weight);
  MoveLeaves(*block->colour, *grids_->colour);
  if (block->labels) {
    if (!labels_) {
      labels_ = std::make_shared<LabelLayer>();
      labels_->grid = LabelGrid::create(0);
      labels_->grid->setName("label");
      labels_->grid->setTransform(grids_->tsdf->transformPtr());
    }
    for (auto it = block->labels->cbeginValueOn(); it; ++it) {
      ++labels_->counts.by_provenance[(*it >> 16) & 3];
    }
    MoveLeaves(*block->labels, *labels_->grid);
  }
  return Status::Ok();
}

void TsdfMap::RestoreFramesFused(uint64_t frames_fused) { grids_->frames_fused = frames_fused; }

void TsdfMap::HoldBlocks(std::span<const uint64_t> block_keys, bool hold) {
  for (uint64_t key : block_keys) {
    if (hold) {
      grids_->pages.held.insert(key);
    } else {
      grids_->pages.held.erase(key);
    }
  }
}

std::pair<uint64_t, uint64_t> TsdfMap::ContentChecksums() const {
  uint64_t geometry = 0xcbf29ce484222325ull, labels = geometry;
  HashLeaves(*grids_->tsdf, &geometry);
  HashLeaves(*grids_->weight, &geometry);
  HashLeaves(*grids_->colour, &geometry);
  if (labels_) HashLeaves(*labels_->grid, &labels);
  return {geometry, labels};
}

Status TsdfMap::ExportGrids(const std::string& path) const {
  openvdb::GridPtrVec grids{grids_->tsdf, grids_->weight, grids_->colour};
  if (labels_) grids.push_back(labels_->grid);
  try {
    openvdb::io::File file(path);
    file.setCompression(openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
    file.write(grids);
    file.close();
  } catch (const std::exception& e) {
    return {StatusCode::kUnavailable, "cannot write " + path + ": " + e.what()};
  }
  return Status::Ok();
}

}  // namespace paintbrush::map
