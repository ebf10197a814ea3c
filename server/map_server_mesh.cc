// MapServer's side of remote viewing: the blocks fusion changed, a block's values copied under
// the shared map lock for the mesher (server/mesh/mesh_streamer.h), which meshes them outside any
// lock, and each member's newest camera for the viewers' stats.
#include <chrono>
#include <set>
#include <thread>

#include "common/stage_timer.h"
#include "server/map_server.h"

namespace paintbrush::server {

mesh::MeshStreamerOptions MeshStreamerOptionsFromProto(const proto::MeshOptions& in) {
  mesh::MeshStreamerOptions out;
  out.block_voxels = in.block_voxels();
  out.max_blocks_per_s = in.max_blocks_per_s();
  out.period_ms = in.period_ms();
  out.meshing.min_weight = in.min_weight();
  out.max_cpu_fraction = in.max_cpu_fraction();
  out.nice = in.nice();
  out.far_delay_ms_per_m = in.far_delay_ms_per_m();
  out.sample_batch = in.sample_batch();
  out.min_resend_ms = in.min_resend_ms();
  out.draco.colour_bits = in.colour_bits();
  out.fusion_yield_ms = in.fusion_yield_ms();
  out.live_far_lod = in.live_far_lod();
  out.live_near_m = in.live_near_m();
  out.settle_ms = in.settle_ms();
  return out;
}

std::vector<mesh::LimitedViewer> MapServer::LimitedViewers() const {
  std::vector<mesh::LimitedViewer> out;
  std::lock_guard lock(clients_mutex_);
  for (const auto& [session_id, members] : sessions_) {
    for (const auto& [client_id, member] : members) {
      if (!(member.max_kbps > 0) || !member.present) continue;
      mesh::LimitedViewer viewer{client_id, member.max_kbps, std::nullopt};
      auto followed = members.find(member.follow);
      if (followed != members.end() && followed->second.T_W_C_latest)
        viewer.focus_W = followed->second.T_W_C_latest->translation();
      out.push_back(std::move(viewer));
    }
  }
  return out;
}

std::unique_ptr<mesh::ViewerStreams> MapServer::StartViewerStreams(
    const transport::Participant& participant, const std::string& partition) {
  if (!options_.mesh().enabled()) return nullptr;
  mesh::MeshStreamerOptions meshing = MeshStreamerOptionsFromProto(options_.mesh());
  meshing.voxel_size_m = options_.map().voxel_size_m();
  mesh::ViewerStreams::Hooks hooks;
  hooks.viewers = [this] { return LimitedViewers(); };
  hooks.sample = [this](const std::vector<Eigen::Vector3i>& blocks) {
    return SampleBlocks(blocks);
  };
  return std::make_unique<mesh::ViewerStreams>(mesh::ViewerStreamsOptions{}, meshing,
                                               std::move(hooks), participant, partition);
}

std::unique_ptr<mesh::MeshStreamer> MapServer::StartMeshStreamer(
    std::function<void(const mesh::EncodedBlock&)> publish) {
  if (!options_.mesh().enabled()) return nullptr;
  mesh::MeshStreamerOptions options = MeshStreamerOptionsFromProto(options_.mesh());
  options.voxel_size_m = options_.map().voxel_size_m();
  mesh::MeshStreamerHooks hooks;
  hooks.take_dirty = [this] { return TakeDirtyBlocks(); };
  hooks.wait_dirty = [this](int timeout_ms) { return WaitForDirtyBlocks(timeout_ms); };
  hooks.wait_fusion = [this](int max_ms) { return WaitWhileFusing(max_ms); };
  // The surface nets mesh sign changes at most max_jump_voxels apart between samples observed
  // min_weight: the map rules out blocks that have none before copying them whole.
  const map::SurfaceTest test{0.5 * options.meshing.max_jump_voxels * options.voxel_size_m,
                              options.meshing.min_weight};
  hooks.sample = [this, test](const std::vector<Eigen::Vector3i>& blocks) {
    return SampleBlocks(blocks, test);
  };
  hooks.member_positions = [this] { return MemberPositions(); };
  hooks.publish = std::move(publish);
  return std::make_unique<mesh::MeshStreamer>(options, std::move(hooks));
}

void MapServer::NoteMemberCamera(const ClientKey& who, const PinholeCamera& camera,
                                 const Eigen::Isometry3d& T_W_C) {
  std::lock_guard lock(clients_mutex_);
  auto session = sessions_.find(who.session_id);
  if (session == sessions_.end()) return;
  auto member = session->second.find(who.client_id);
  if (member == session->second.end()) return;
  member->second.T_W_C_latest = T_W_C;
  member->second.camera_latest = camera;
}

void MapServer::MarkBlocksDirty(const std::vector<Eigen::Vector3i>& leaf_origins) {
  if (!options_.mesh().enabled() || leaf_origins.empty()) return;
  const int block_voxels = options_.mesh().block_voxels();
  // A leaf's voxels are samples of its block and, where it lies on a face of the block, of the
  // neighbour across that face (whose one-voxel border reaches into it). Most leaves share
  // their blocks: gathered into a set first, so the shared map sees each block once.
  std::set<Eigen::Vector3i, mesh::BlockLess> blocks;
  for (const Eigen::Vector3i& origin : leaf_origins) {
    const Eigen::Vector3i block = map::BlockOfVoxel(origin, block_voxels);
    const Eigen::Vector3i first = block * block_voxels;
    Eigen::Vector3i lo, hi;
    for (int axis = 0; axis < 3; ++axis) {
      lo[axis] = origin[axis] == first[axis] ? -1 : 0;
      hi[axis] = origin[axis] + 8 == first[axis] + block_voxels ? 1 : 0;
    }
    for (int dx = lo.x(); dx <= hi.x(); ++dx) {
      for (int dy = lo.y(); dy <= hi.y(); ++dy) {
        for (int dz = lo.z(); dz <= hi.z(); ++dz)
          blocks.insert(block + Eigen::Vector3i(dx, dy, dz));
      }
    }
  }
  const int64_t now = WallClockNs();
  {
    std::lock_guard lock(dirty_blocks_mutex_);
    for (const Eigen::Vector3i& block : blocks) dirty_blocks_.try_emplace(block, now);
  }
  dirty_blocks_cv_.notify_all();
}

double MapServer::WaitWhileFusing(double max_ms) {
  Stopwatch watch;
  while (frames_fusing_.load(std::memory_order_acquire) > 0 && watch.ElapsedMs() < max_ms) {
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  return watch.ElapsedMs();
}

bool MapServer::WaitForDirtyBlocks(int timeout_ms) {
  std::unique_lock lock(dirty_blocks_mutex_);
  return dirty_blocks_cv_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                                   [this] { return !dirty_blocks_.empty(); });
}

std::vector<mesh::DirtyBlock> MapServer::TakeDirtyBlocks() {
  std::vector<mesh::DirtyBlock> out;
  std::lock_guard lock(dirty_blocks_mutex_);
  out.reserve(dirty_blocks_.size());
  for (const auto& [block, changed_ns] : dirty_blocks_) out.push_back({block, changed_ns});
  dirty_blocks_.clear();
  return out;
}

map::BlockSamples MapServer::SampleBlock(const Eigen::Vector3i& block) {
  Stopwatch watch;
  map::BlockSamples samples;
  {
    std::shared_lock lock(map_mutex_);
    samples = map_->SampleBlock(block, options_.mesh().block_voxels());
  }
  timings_.Add("mesh_sample", watch.ElapsedMs());
  return samples;
}

std::vector<map::BlockSamples> MapServer::SampleBlocks(const std::vector<Eigen::Vector3i>& blocks,
                                                       const map::SurfaceTest& test) {
  Stopwatch watch;
  std::vector<map::BlockSamples> samples;
  samples.reserve(blocks.size());
  {
    std::shared_lock lock(map_mutex_);
    for (const Eigen::Vector3i& block : blocks) {
      // A fusion step waiting for the map goes first: it waits for one block's copy, not for a
      // batch's. The shared mutex lets readers in while a writer waits, so the copy steps aside.
      if (fusion_lock_waiting_.load(std::memory_order_acquire) > 0) {
        lock.unlock();
        YieldUntilTaken(fusion_lock_waiting_, 1);
        lock.lock();
      }
      samples.push_back(map_->SampleBlock(block, options_.mesh().block_voxels(), test));
    }
  }
  timings_.Add("mesh_sample", watch.ElapsedMs());
  return samples;
}

std::vector<Eigen::Vector3d> MapServer::MemberPositions() const {
  std::vector<Eigen::Vector3d> out;
  std::lock_guard lock(clients_mutex_);
  for (const auto& [session_id, members] : sessions_) {
    for (const auto& [client_id, member] : members) {
      if (member.T_W_C_latest) out.push_back(member.T_W_C_latest->translation());
    }
  }
  return out;
}

}  // namespace paintbrush::server
