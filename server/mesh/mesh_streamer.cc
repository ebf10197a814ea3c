#include "server/mesh/mesh_streamer.h"

#include <algorithm>
#include <utility>

#include "common/stage_timer.h"

namespace paintbrush::mesh {

Result<EncodedBlock> EncodeBlock(const map::BlockSamples& samples, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco) {
  EncodedBlock out;
  out.block = samples.block;
  out.block_voxels = samples.block_voxels;
  out.voxel_size_m = samples.voxel_size_m;
  out.map_version = samples.map_version;
  out.lod = lod;
  Stopwatch watch;
  const map::BlockSamples coarse = CoarsenSamples(samples, lod);
  const BlockMesh mesh = MeshBlock(coarse, meshing);
  out.mesh_ms = watch.ElapsedMs();
  if (mesh.empty()) return out;
  watch.Restart();
  const BlockBounds bounds = BoundsOfBlock(coarse.block, coarse.block_voxels, coarse.voxel_size_m);
  Result<std::string> bytes = EncodeBlockMesh(mesh, bounds, coarse.voxel_size_m, draco);
  if (!bytes.ok()) return bytes.status();
  out.encode_ms = watch.ElapsedMs();
  out.draco = std::move(bytes).value();
  out.vertex_count = static_cast<uint32_t>(mesh.vertex_count());
  out.face_count = static_cast<uint32_t>(mesh.face_count());
  out.raw_ply_bytes = RawPlyBytes(mesh);
  return out;
}

Status MeshStreamerOptions::Validate() const {
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "server option mesh." + field + " " + why);
  };
  if (block_voxels < 8 || block_voxels > 256 || block_voxels % 8 != 0)
    return bad("block_voxels", "must be a multiple of 8 in 8..256");
  if (!(max_blocks_per_s > 0)) return bad("max_blocks_per_s", "must be > 0");
  if (period_ms < 1 || period_ms > 10000) return bad("period_ms", "must be in 1..10000");
  if (Status s = meshing.Validate(); !s.ok()) return bad("min_weight", s.message());
  return Status::Ok();
}

MeshStreamer::MeshStreamer(const MeshStreamerOptions& options, TakeDirty take_dirty, Sample sample,
                           Publish publish)
    : options_(options),
      take_dirty_(std::move(take_dirty)),
      sample_(std::move(sample)),
      publish_(std::move(publish)) {
  thread_ = std::thread([this] { Loop(); });
}

MeshStreamer::~MeshStreamer() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MeshStreamer::TakeChangesLocked() {
  for (const DirtyBlock& dirty : take_dirty_()) {
    auto [it, inserted] = pending_.try_emplace(dirty.block, dirty);
    if (!inserted) {
      ++stats_.changes_merged;  // sent once, with the latency of its first unsent change
      it->second.changed_ns = std::min(it->second.changed_ns, dirty.changed_ns);
    }
  }
}

std::vector<DirtyBlock> MeshStreamer::NextBatchLocked(size_t budget) {
  std::vector<DirtyBlock> batch;
  for (const auto& [block, dirty] : pending_) batch.push_back(dirty);
  const size_t n = std::min(budget, batch.size());
  std::partial_sort(
      batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n), batch.end(),
      [](const DirtyBlock& a, const DirtyBlock& b) { return a.changed_ns < b.changed_ns; });
  batch.resize(n);
  for (const DirtyBlock& dirty : batch) pending_.erase(dirty.block);
  return batch;
}

void MeshStreamer::SendBlock(const DirtyBlock& dirty) {
  const map::BlockSamples samples = sample_(dirty.block);
  Result<EncodedBlock> encoded = EncodeBlock(samples, 0, options_.meshing, options_.draco);
  if (!encoded.ok()) {
    std::lock_guard lock(mutex_);
    ++stats_.encode_failures;
    pending_.try_emplace(dirty.block, dirty);
    return;
  }
  encoded->block = dirty.block;
  encoded->block_voxels = options_.block_voxels;
  encoded->changed_ns = dirty.changed_ns;
  const bool has_surface = !encoded->draco.empty();
  // A block without surface is sent only to clear what viewers hold of it.
  if (has_surface || with_surface_.count(dirty.block) != 0) {
    publish_(*encoded);
    std::lock_guard lock(mutex_);
    ++stats_.blocks_sent;
    stats_.bytes_sent += encoded->draco.size();
  }
  if (has_surface) {
    with_surface_.insert(dirty.block);
  } else {
    with_surface_.erase(dirty.block);
  }
}

void MeshStreamer::Loop() {
  const auto period = std::chrono::milliseconds(options_.period_ms);
  double tokens = 0;
  auto last = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_);
  while (!stop_) {
    cv_.wait_for(lock, period, [this] { return stop_; });
    if (stop_) break;
    TakeChangesLocked();
    const auto now = std::chrono::steady_clock::now();
    // A token bucket of max_blocks_per_s with one period's burst.
    const double per_period = options_.max_blocks_per_s * options_.period_ms / 1000.0;
    tokens = std::min(
        std::max(1.0, per_period),
        tokens + options_.max_blocks_per_s * std::chrono::duration<double>(now - last).count());
    last = now;
    std::vector<DirtyBlock> batch = NextBatchLocked(static_cast<size_t>(tokens));
    tokens -= static_cast<double>(batch.size());
    busy_ = !batch.empty();
    lock.unlock();
    for (const DirtyBlock& dirty : batch) SendBlock(dirty);
    lock.lock();
    busy_ = false;
    cv_.notify_all();
  }
}

bool MeshStreamer::WaitIdle(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6));
  std::unique_lock lock(mutex_);
  while (std::chrono::steady_clock::now() < deadline) {
    TakeChangesLocked();
    if (pending_.empty() && !busy_) return true;
    cv_.wait_until(
        lock, std::min(deadline, std::chrono::steady_clock::now() + std::chrono::milliseconds(20)));
  }
  return false;
}

MeshStreamerStats MeshStreamer::Stats() const {
  std::lock_guard lock(mutex_);
  MeshStreamerStats stats = stats_;
  stats.blocks_pending = pending_.size();
  return stats;
}

}  // namespace paintbrush::mesh
