// Paging of the map's blocks to disk and back: a block (the leaves under one level-1 node, in
// every grid) is written as one OpenVDB file holding the block's part of the TSDF, weight, colour
// and label grids, then dropped from memory; brought back, its leaves return bit for bit and its
// surface bricks are recomputed from them.
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <openvdb/io/Stream.h>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

constexpr double kMiB = 1024.0 * 1024.0;
// Paging out stops at this share of the cap, so that the next frames' new leaves fit under it.
constexpr double kPageOutTarget = 0.9;

std::string PageFileName(const std::string& dir, const openvdb::Coord& origin) {
  return dir + "/block_" + std::to_string(origin.x()) + "_" + std::to_string(origin.y()) + "_" +
         std::to_string(origin.z()) + ".vdb";
}

std::string FreshPageDir() {
  static std::atomic<int> counter{0};
  return (std::filesystem::temp_directory_path() /
          ("paintbrush-pages-" + std::to_string(getpid()) + "-" + std::to_string(counter++)))
      .string();
}

// Writes `bytes` to `path` atomically: a temporary file beside it, synced, renamed over it, and
// the folder synced so that the rename itself survives a crash.
Status WriteFileAtomically(const std::string& path, const std::string& bytes) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    return {StatusCode::kUnavailable,
            "cannot create page file " + tmp + ": " + std::strerror(errno)};
  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      return {StatusCode::kUnavailable, "cannot write page file " + tmp + ": " + why};
    }
    written += static_cast<size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    return {StatusCode::kUnavailable, "cannot commit page file " + path + ": " + why};
  }
  const std::string dir = std::filesystem::path(path).parent_path().string();
  if (const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return Status::Ok();
}

// FNV-1a over bytes.
void Hash(const void* data, size_t size, uint64_t* h) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) *h = (*h ^ bytes[i]) * 0x100000001b3ull;
}

// A checksum of the grids' leaves (origins, value masks, voxel values) in tree order. OpenVDB's
// files carry none where a buffer does not compress, so the page file stores this one in its
// metadata and a read compares it.
uint64_t Checksum(const openvdb::GridPtrVec& grids) {
  uint64_t h = 0xcbf29ce484222325ull;
  const auto hash_grid = [&h](const auto& grid) {
    for (auto it = grid.tree().cbeginLeaf(); it; ++it) {
      const openvdb::Coord origin = it->origin();
      Hash(origin.data(), 3 * sizeof(int32_t), &h);
      for (int w = 0; w < 8; ++w) {
        const uint64_t word = it->getValueMask().template getWord<uint64_t>(w);
        Hash(&word, sizeof(word), &h);
      }
      Hash(it->buffer().data(), it->SIZE * sizeof(*it->buffer().data()), &h);
    }
  };
  for (const openvdb::GridBase::Ptr& grid : grids) {
    Hash(grid->getName().data(), grid->getName().size(), &h);
    if (const auto tsdf = openvdb::gridConstPtrCast<TsdfGrid>(grid)) hash_grid(*tsdf);
    if (const auto weight = openvdb::gridConstPtrCast<WeightGrid>(grid)) hash_grid(*weight);
    if (const auto ints = openvdb::gridConstPtrCast<ColourGrid>(grid)) hash_grid(*ints);
  }
  return h;
}
constexpr char kChecksumKey[] = "paintbrush_leaf_checksum";

// A copy of the block's leaves of `grid` (name, class and transform kept), or nullptr when the
// block holds none of them.
template <typename GridT>
typename GridT::Ptr CopyBlock(const GridT& grid, const openvdb::Coord& origin) {
  using Node = typename GridT::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  using Leaf = typename GridT::TreeType::LeafNodeType;
  const Node* node = grid.tree().template probeConstNode<Node>(origin);
  typename GridT::Ptr out = GridT::create(grid.background());
  out->setName(grid.getName());
  out->setGridClass(grid.getGridClass());
  out->setTransform(grid.transform().copy());
  if (node == nullptr) return out;
  for (auto it = node->cbeginChildOn(); it; ++it) out->tree().addLeaf(new Leaf(*it));
  return out;
}

// Bytes of the block's node in `grid` (0 when it has none).
template <typename GridT>
uint64_t BlockBytes(const GridT& grid, const openvdb::Coord& origin) {
  using Node = typename GridT::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  const Node* node = grid.tree().template probeConstNode<Node>(origin);
  return node != nullptr ? node->memUsage() : 0;
}

// Removes the block's node (and its leaves) from `grid`.
template <typename GridT>
void DropBlock(GridT& grid, const openvdb::Coord& origin) {
  using Node = typename GridT::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
  delete grid.tree().template stealNode<Node>(origin, grid.background(), false);
}

// Moves the leaves of `from` (a grid read from a page file) into `to`, replacing any there.
template <typename GridT>
void MergeLeaves(GridT& from, GridT& to) {
  using Leaf = typename GridT::TreeType::LeafNodeType;
  std::vector<Leaf*> leaves;
  from.tree().stealNodes(leaves);
  for (Leaf* leaf : leaves) to.tree().addLeaf(leaf);
}

template <typename GridT>
typename GridT::Ptr FindGrid(const openvdb::GridPtrVec& grids, const char* name) {
  for (const openvdb::GridBase::Ptr& grid : grids) {
    if (grid && grid->getName() == name) return openvdb::gridPtrCast<GridT>(grid);
  }
  return nullptr;
}

template <typename GridT>
bool LeavesInside(const GridT& grid, const openvdb::Coord& origin) {
  for (auto it = grid.tree().cbeginLeaf(); it; ++it) {
    if (BlockOrigin(it->origin()) != origin) return false;
  }
  return true;
}

Result<BlockGrids> ReadBlock(const std::string& path, const openvdb::Coord& origin) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kNotFound, "page file " + path + " is missing");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return DecodeBlockFile(bytes, "page file " + path, origin);
}

// Distance from p to the box of the block at `origin` (index space scaled by voxel), metres.
double DistanceToBlock(const Eigen::Vector3d& p_W, const openvdb::Coord& origin, double voxel) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    const double lo = (origin[a] - 0.5) * voxel, hi = (origin[a] + kBlockDim - 0.5) * voxel;
    const double gap = std::max({lo - p_W[a], 0.0, p_W[a] - hi});
    d2 += gap * gap;
  }
  return std::sqrt(d2);
}

// Labels of the block's label leaves by provenance.
std::array<uint64_t, 4> CountByProvenance(const LabelGrid& labels) {
  std::array<uint64_t, 4> counts = {};
  for (auto it = labels.cbeginValueOn(); it; ++it) ++counts[(*it >> 16) & 3];
  return counts;
}

}  // namespace

Result<BlockGrids> DecodeBlockFile(const std::string& bytes, const std::string& name,
                                   const openvdb::Coord& origin) {
  BlockGrids block;
  try {
    std::istringstream stream(bytes);
    openvdb::io::Stream vdb(stream);
    const openvdb::GridPtrVecPtr grids = vdb.getGrids();
    const openvdb::MetaMap::Ptr meta = vdb.getMetadata();
    const auto checksum = meta ? meta->getMetadata<openvdb::Int64Metadata>(kChecksumKey) : nullptr;
    if (!grids || !checksum || static_cast<uint64_t>(checksum->value()) != Checksum(*grids)) {
      return Status(StatusCode::kUnparsablePayload,
                    name + " is corrupt: its checksum does not match");
    }
    {
      block.tsdf = FindGrid<TsdfGrid>(*grids, "tsdf");
      block.weight = FindGrid<WeightGrid>(*grids, "weight");
      block.colour = FindGrid<ColourGrid>(*grids, "colour_rgb");
      block.labels = FindGrid<LabelGrid>(*grids, "label");
    }
  } catch (const std::exception& e) {
    return Status(StatusCode::kUnparsablePayload, name + " is corrupt: " + std::string(e.what()));
  }
  if (!block.tsdf || !block.weight || !block.colour) {
    return Status(StatusCode::kUnparsablePayload,
                  name + " is corrupt: a grid is missing or of the wrong type");
  }
  const size_t leaves = block.tsdf->tree().leafCount();
  if (block.weight->tree().leafCount() != leaves || block.colour->tree().leafCount() != leaves ||
      !LeavesInside(*block.tsdf, origin) || !LeavesInside(*block.weight, origin) ||
      !LeavesInside(*block.colour, origin) ||
      (block.labels && !LeavesInside(*block.labels, origin))) {
    return Status(StatusCode::kUnparsablePayload,
                  name + " is corrupt: its leaves do not fit its block");
  }
  return block;
}

Result<std::string> EncodeBlockFile(const openvdb::GridPtrVec& grids, const std::string& name) {
  std::ostringstream bytes;
  try {
    openvdb::io::Stream vdb(bytes);
    vdb.setCompression(openvdb::io::COMPRESS_ZIP);  // zlib's checksum catches corrupt files
    openvdb::MetaMap meta;
    meta.insertMeta(kChecksumKey, openvdb::Int64Metadata(static_cast<int64_t>(Checksum(grids))));
    vdb.write(grids, meta);
  } catch (const std::exception& e) {
    return Status(StatusCode::kUnavailable, "cannot encode " + name + ": " + e.what());
  }
  return bytes.str();
}

uint64_t TsdfMap::ResidentBytes() const {
  return grids_->tsdf->memUsage() + grids_->weight->memUsage() + grids_->colour->memUsage() +
         (labels_ ? labels_->grid->memUsage() : 0);
}

PagingStats TsdfMap::Paging() const {
  PagingStats stats;
  stats.resident_leaves = grids_->tsdf->tree().leafCount();
  stats.paged_leaves = grids_->pages.paged_leaves;
  stats.paged_blocks = grids_->pages.paged.size();
  stats.refused_blocks = grids_->pages.refused.size();
  stats.resident_bytes = ResidentBytes();
  stats.page_outs = grids_->pages.page_outs;
  stats.page_ins = grids_->pages.page_ins;
  return stats;
}

Status TsdfMap::PageOutBlock(uint64_t block_key, uint64_t* freed) {
  PageTable& pages = grids_->pages;
  const openvdb::Coord origin = LeafOriginFromKey(block_key);
  if (pages.dir.empty()) pages.dir = options_.page_dir.empty() ? FreshPageDir() : options_.page_dir;
  std::error_code error;
  std::filesystem::create_directories(pages.dir, error);
  const std::string path = PageFileName(pages.dir, origin);
  openvdb::GridPtrVec grids{CopyBlock(*grids_->tsdf, origin), CopyBlock(*grids_->weight, origin),
                            CopyBlock(*grids_->colour, origin)};
  LabelGrid::Ptr labels = labels_ ? CopyBlock(*labels_->grid, origin) : nullptr;
  if (labels && labels->tree().leafCount() != 0) grids.push_back(labels);
  Result<std::string> bytes = EncodeBlockFile(grids, "page file " + path);
  if (!bytes.ok()) return bytes.status();
  if (Status s = WriteFileAtomically(path, *bytes); !s.ok()) return s;

  PagedBlock block;
  *freed = BlockBytes(*grids_->tsdf, origin) + BlockBytes(*grids_->weight, origin) +
           BlockBytes(*grids_->colour, origin) + (labels_ ? BlockBytes(*labels_->grid, origin) : 0);
  const TsdfGrid& tsdf = static_cast<const TsdfGrid&>(*grids[0]);
  block.leaves = static_cast<uint32_t>(tsdf.tree().leafCount());
  if (labels) block.labels_by_provenance = CountByProvenance(*labels);
  for (auto it = tsdf.tree().cbeginLeaf(); it; ++it) {
    grids_->surface_bricks.erase(LeafKey(it->origin()));
  }
  DropBlock(*grids_->tsdf, origin);
  DropBlock(*grids_->weight, origin);
  DropBlock(*grids_->colour, origin);
  if (labels_) DropBlock(*labels_->grid, origin);
  pages.paged_leaves += block.leaves;
  pages.paged[block_key] = block;
  ++pages.page_outs;
  return Status::Ok();
}

Status TsdfMap::PageInBlock(uint64_t block_key) {
  PageTable& pages = grids_->pages;
  const auto paged = pages.paged.find(block_key);
  if (paged == pages.paged.end()) return Status::Ok();
  const openvdb::Coord origin = LeafOriginFromKey(block_key);
  const std::string path = PageFileName(pages.dir, origin);
  Result<BlockGrids> block = ReadBlock(path, origin);
  const PagedBlock on_disk = paged->second;
  pages.paged_leaves -= on_disk.leaves;
  pages.paged.erase(paged);
  if (!block.ok()) {
    pages.refused[block_key] = block.status();
    return block.status();
  }
  // The surface bricks of the returning leaves, as fusion left them.
  const float surface_band = 0.5f * static_cast<float>(options_.truncation_m());
  for (auto it = block->tsdf->tree().cbeginLeaf(); it; ++it) {
    const SurfaceBricks bricks = SurfaceBricksOf(*it, surface_band);
    if (bricks.mask != 0) grids_->surface_bricks[LeafKey(it->origin())] = bricks;
  }
  MergeLeaves(*block->tsdf, *grids_->tsdf);
  MergeLeaves(*block->weight, *grids_->weight);
  MergeLeaves(*block->colour, *grids_->colour);
  if (block->labels) {
    // Labels of provenances cleared while the block was away go now (already uncounted).
    for (auto it = block->labels->beginValueOn(); it; ++it) {
      if ((on_disk.cleared_provenances >> ((*it >> 16) & 3)) & 1) {
        it.setValue(0);
        it.setValueOff();
      }
    }
    if (!labels_) {
      labels_ = std::make_shared<LabelLayer>();
      labels_->grid = LabelGrid::create(0);
      labels_->grid->setName("label");
      labels_->grid->setTransform(grids_->tsdf->transformPtr());
    }
    MergeLeaves(*block->labels, *labels_->grid);
  }
  std::error_code error;
  std::filesystem::remove(path, error);
  ++pages.page_ins;
  return Status::Ok();
}

bool TsdfMap::BlockUsable(uint64_t block_key) {
  if (grids_->pages.refused.count(block_key) != 0) return false;
  return PageInBlock(block_key).ok();
}

void TsdfMap::PrepareFusionLeaves(std::vector<uint64_t>* leaf_keys) {
  const PageTable& pages = grids_->pages;
  if (pages.paged.empty() && pages.refused.empty() && pages.held.empty()) return;
  std::unordered_map<uint64_t, bool> usable;  // BlockKey -> usable
  const auto keep = [&](uint64_t leaf_key) {
    const uint64_t block = BlockKey(LeafOriginFromKey(leaf_key));
    auto [it, inserted] = usable.try_emplace(block, true);
    if (inserted) it->second = pages.held.count(block) == 0 && BlockUsable(block);
    return it->second;
  };
  leaf_keys->erase(std::remove_if(leaf_keys->begin(), leaf_keys->end(),
                                  [&](uint64_t key) { return !keep(key); }),
                   leaf_keys->end());
}

Status TsdfMap::PageInNear(const Eigen::Vector3d& p_W, double radius_m) {
  std::vector<uint64_t> near;
  for (const auto& [key, block] : grids_->pages.paged) {
    if (DistanceToBlock(p_W, LeafOriginFromKey(key), options_.voxel_size_m) <= radius_m) {
      near.push_back(key);
    }
  }
  std::sort(near.begin(), near.end());  // a deterministic order of page-ins
  Status first = Status::Ok();
  for (uint64_t key : near) {
    Status s = PageInBlock(key);
    if (!s.ok() && first.ok()) first = s;
  }
  return first;
}

namespace {

// An upper bound of grid.memUsage() from its node counts: counting nodes visits only the internal
// nodes, where memUsage() visits every leaf (milliseconds for a street's map, with the map held
// exclusively after every frame).
template <typename GridT>
uint64_t MemoryBound(const GridT& grid) {
  using RootT = typename GridT::TreeType::RootNodeType;
  using UpperT = typename RootT::ChildNodeType;
  using LowerT = typename UpperT::ChildNodeType;
  using LeafT = typename LowerT::ChildNodeType;
  const std::vector<openvdb::Index32> counts = grid.tree().nodeCount();  // by level, leaves first
  constexpr uint64_t kRootEntryBytes = 128;  // the root's table entry of an upper node, generously
  return sizeof(GridT) + sizeof(RootT) +
         counts[0] * (sizeof(LeafT) + LeafT::SIZE * sizeof(typename LeafT::ValueType)) +
         counts[1] * sizeof(LowerT) + counts[2] * (sizeof(UpperT) + kRootEntryBytes);
}

}  // namespace

Status TsdfMap::EnforceResidentCap(std::span<const Eigen::Vector3d> keep_W, double keep_radius_m) {
  const double cap = options_.max_resident_mib * kMiB;
  const uint64_t bound = MemoryBound(*grids_->tsdf) + MemoryBound(*grids_->weight) +
                         MemoryBound(*grids_->colour) + (labels_ ? MemoryBound(*labels_->grid) : 0);
  if (static_cast<double>(bound) <= cap) return Status::Ok();  // far from the cap: nothing to do
  uint64_t resident = ResidentBytes();
  if (static_cast<double>(resident) <= cap) return Status::Ok();
  // The resident blocks, farthest from every point first.
  std::vector<const BlockNode*> nodes;
  grids_->tsdf->tree().getNodes(nodes);
  std::vector<std::pair<double, uint64_t>> candidates;
  for (const BlockNode* node : nodes) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& p : keep_W) {
      nearest = std::min(nearest, DistanceToBlock(p, node->origin(), options_.voxel_size_m));
    }
    if (nearest > keep_radius_m) candidates.emplace_back(nearest, LeafKey(node->origin()));
  }
  std::sort(candidates.begin(), candidates.end(), std::greater<>());
  for (const auto& [distance, key] : candidates) {
    if (static_cast<double>(resident) <= kPageOutTarget * cap) break;
    uint64_t freed = 0;
    if (Status s = PageOutBlock(key, &freed); !s.ok()) return s;
    resident -= std::min(resident, freed);
  }
  return Status::Ok();
}

}  // namespace paintbrush::map
