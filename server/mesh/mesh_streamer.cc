#include "server/mesh/mesh_streamer.h"

#include <pthread.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <functional>
#include <limits>
#include <utility>

#include "common/stage_timer.h"

namespace paintbrush::mesh {

Result<EncodedBlock> EncodeBlock(const map::BlockSamples& samples, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco) {
  // At full detail the samples are meshed as they are (CoarsenSamples would copy them whole).
  if (lod <= 0) return EncodeLevel(samples, 0, meshing, draco);
  Stopwatch watch;
  const map::BlockSamples coarse = CoarsenSamples(samples, lod);
  const double coarsen_ms = watch.ElapsedMs();
  Result<EncodedBlock> out = EncodeLevel(coarse, lod, meshing, draco);
  if (out.ok()) out->mesh_ms += coarsen_ms;
  return out;
}

Result<EncodedBlock> EncodeLevel(const map::BlockSamples& coarse, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco) {
  EncodedBlock out;
  out.block = coarse.block;
  out.block_voxels = coarse.block_voxels << lod;
  out.voxel_size_m = coarse.voxel_size_m / (1 << lod);
  out.map_version = coarse.map_version;
  out.lod = lod;
  // The map found no edge the mesher would mesh (SurfaceTest): nothing to scan.
  if (coarse.surface_ruled_out) return out;
  Stopwatch watch;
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
  if (!(max_cpu_fraction > 0 && max_cpu_fraction <= 1))
    return bad("max_cpu_fraction", "must be in (0, 1]");
  if (nice < 0 || nice > 19) return bad("nice", "must be in 0..19");
  if (!(far_delay_ms_per_m >= 0 && far_delay_ms_per_m <= 10000))
    return bad("far_delay_ms_per_m", "must be in 0..10000");
  if (sample_batch < 1 || sample_batch > 1024) return bad("sample_batch", "must be in 1..1024");
  if (min_resend_ms < 0 || min_resend_ms > 60000)
    return bad("min_resend_ms", "must be in 0..60000");
  if (fusion_yield_ms < 0 || fusion_yield_ms > 10000)
    return bad("fusion_yield_ms", "must be in 0..10000");
  if (live_far_lod < 0 || live_far_lod > 3 || (block_voxels >> live_far_lod) < 2)
    return bad("live_far_lod", "must be in 0..3 and leave blocks of at least 2 cells");
  if (!(live_near_m >= 0 && live_near_m <= 1e4)) return bad("live_near_m", "must be in 0..10000");
  if (settle_ms < 0 || settle_ms > 60000) return bad("settle_ms", "must be in 0..60000");
  if (!(voxel_size_m > 0)) return bad("voxel_size_m", "must be > 0");
  if (draco.colour_bits < 1 || draco.colour_bits > 8) return bad("colour_bits", "must be in 1..8");
  if (Status s = meshing.Validate(); !s.ok()) return bad("min_weight", s.message());
  return Status::Ok();
}

namespace {

double ThreadCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) / 1e6;
}

// A Linux thread's nice value is its own: setpriority on its thread id. Raising it needs no
// privilege; a failure leaves the thread at its priority (meshing still works, only sooner).
void LowerThreadPriority(int nice) {
  if (nice > 0) setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), nice);
}

}  // namespace

MeshStreamer::MeshStreamer(const MeshStreamerOptions& options, MeshStreamerHooks hooks)
    : options_(options), hooks_(std::move(hooks)) {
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
  for (const DirtyBlock& dirty : hooks_.take_dirty()) {
    ++stats_.blocks_taken;
    auto [it, inserted] = pending_.try_emplace(dirty.block, dirty);
    if (!inserted && it->second.refine) {
      it->second = dirty;  // a change, no longer only a refinement
    } else if (!inserted) {
      ++stats_.changes_merged;  // sent once, with the latency of its first unsent change
      it->second.changed_ns = std::min(it->second.changed_ns, dirty.changed_ns);
    }
  }
}

double MeshStreamer::NearestMemberM(const Eigen::Vector3i& block,
                                    const std::vector<Eigen::Vector3d>& members_W) const {
  const double block_m = options_.block_voxels * options_.voxel_size_m;
  const Eigen::Vector3d centre_W = (block.cast<double>().array() + 0.5) * block_m;
  double nearest_m = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& p_W : members_W)
    nearest_m = std::min(nearest_m, (centre_W - p_W).norm());
  return nearest_m;
}

int MeshStreamer::LodOf(const DirtyBlock& dirty, double nearest_m) const {
  // Without members every block is as near: full detail.
  if (dirty.refine || !std::isfinite(nearest_m)) return 0;
  return nearest_m > options_.live_near_m ? options_.live_far_lod : 0;
}

void MeshStreamer::QueueRefinesLocked() {
  next_refine_ = std::chrono::steady_clock::time_point::max();
  const int64_t now_ns = WallClockNs();
  const int64_t settle_ns = int64_t{options_.settle_ms} * 1000000;
  for (auto it = coarse_.begin(); it != coarse_.end();) {
    const auto& [block, sent_ns] = *it;
    if (pending_.count(block) != 0) {  // changed again: its next send picks its level
      ++it;
      continue;
    }
    if (now_ns - sent_ns >= settle_ns) {
      pending_.emplace(block, DirtyBlock{block, sent_ns, /*refine=*/true, 0});
      it = coarse_.erase(it);
      continue;
    }
    next_refine_ =
        std::min(next_refine_, std::chrono::steady_clock::now() +
                                   std::chrono::nanoseconds(sent_ns + settle_ns - now_ns));
    ++it;
  }
}

std::vector<DirtyBlock> MeshStreamer::NextBatchLocked(
    size_t budget, const std::vector<Eigen::Vector3d>& members_W) {
  // When a block is due: its first change (a refinement: its coarse send), later by its distance
  // to the nearest member.
  std::vector<std::pair<double, DirtyBlock>> order;
  order.reserve(pending_.size());
  // A block sent less than min_resend_ms ago waits: its changes meanwhile go out as one.
  const auto now = std::chrono::steady_clock::now();
  const auto min_resend = std::chrono::milliseconds(options_.min_resend_ms);
  next_resend_ = std::chrono::steady_clock::time_point::max();
  for (const auto& [block, dirty] : pending_) {
    auto sent = last_sent_.find(block);
    if (sent != last_sent_.end() && now - sent->second < min_resend) {
      next_resend_ = std::min(next_resend_, sent->second + min_resend);
      continue;
    }
    const double nearest_m = NearestMemberM(block, members_W);
    const double delay_ns =
        std::isfinite(nearest_m) ? options_.far_delay_ms_per_m * 1e6 * nearest_m : 0.0;
    // Refinements after every change (1e18 ns: 30 years later).
    const double due_ns =
        static_cast<double>(dirty.changed_ns) + delay_ns + (dirty.refine ? 1e18 : 0.0);
    DirtyBlock picked = dirty;
    picked.lod = LodOf(dirty, nearest_m);
    order.push_back({due_ns, picked});
  }
  const int64_t now_ns = WallClockNs();
  const size_t n = std::min(budget, order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n), order.end(),
                    [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<DirtyBlock> batch;
  for (size_t i = 0; i < n; ++i) {
    const DirtyBlock& picked = order[i].second;
    batch.push_back(picked);
    pending_.erase(picked.block);
    if (!picked.refine) {
      latency_.Add("picked", static_cast<double>(now_ns - picked.changed_ns) / 1e6);
    }
  }
  return batch;
}

size_t MeshStreamer::BatchBudget(double elapsed_s) {
  const double period_s = options_.period_ms / 1000.0;
  // Token buckets: one period's burst of blocks; two periods' of CPU time (a batch's cost is
  // paid after it ran, so the bucket may go into debt and the next periods pay it back).
  block_tokens_ = std::min(std::max(1.0, options_.max_blocks_per_s * period_s),
                           block_tokens_ + options_.max_blocks_per_s * elapsed_s);
  const double cpu_per_s_ms = 1000 * options_.max_cpu_fraction;
  cpu_tokens_ms_ = std::min(2 * period_s * cpu_per_s_ms, cpu_tokens_ms_ + elapsed_s * cpu_per_s_ms);
  if (cpu_tokens_ms_ <= 0 || block_tokens_ < 1) return 0;
  const double by_cpu = std::ceil(cpu_tokens_ms_ / std::max(0.01, cpu_ms_per_block_));
  return static_cast<size_t>(std::min(std::floor(block_tokens_), by_cpu));
}

void MeshStreamer::SendBlock(const DirtyBlock& dirty, const map::BlockSamples& samples) {
  Result<EncodedBlock> encoded = EncodeBlock(samples, dirty.lod, options_.meshing, options_.draco);
  if (dirty.lod > 0 && encoded.ok() && encoded->draco.empty() && !samples.surface_ruled_out) {
    // A crossing the coarse cells lost (a surface too thin, or too sparsely seen, for them):
    // the block goes at full detail rather than not at all.
    encoded = EncodeLevel(samples, 0, options_.meshing, options_.draco);
  }
  {
    std::lock_guard lock(mutex_);
    ++stats_.blocks_meshed;
    if (encoded.ok()) {
      stats_.mesh_ms += encoded->mesh_ms;
      stats_.encode_ms += encoded->encode_ms;
    } else {
      ++stats_.encode_failures;
      pending_.try_emplace(dirty.block, dirty);
    }
  }
  if (!encoded.ok()) return;
  encoded->block = dirty.block;
  encoded->block_voxels = options_.block_voxels;
  encoded->changed_ns = dirty.refine ? 0 : dirty.changed_ns;  // a refinement changes nothing
  const bool has_surface = !encoded->draco.empty();
  const size_t hash = std::hash<std::string>{}(encoded->draco);
  auto held = with_surface_.find(dirty.block);
  if (has_surface && held != with_surface_.end() && held->second == hash) {
    std::lock_guard lock(mutex_);  // viewers hold these very bytes: nothing changes for them
    ++stats_.unchanged;
    return;
  }
  // A block without surface is sent only to clear what viewers hold of it.
  if (has_surface || held != with_surface_.end()) {
    Stopwatch watch;
    hooks_.publish(*encoded);
    const int64_t now_ns = WallClockNs();
    latency_.Add(dirty.refine ? "refined" : "published",
                 static_cast<double>(now_ns - dirty.changed_ns) / 1e6);
    std::lock_guard lock(mutex_);
    stats_.publish_ms += watch.ElapsedMs();
    ++stats_.blocks_sent;
    stats_.bytes_sent += encoded->draco.size();
    stats_.coarse_sent += encoded->lod > 0;
    stats_.refined += dirty.refine;
    if (encoded->lod > 0) {
      coarse_[dirty.block] = now_ns;
    } else {
      coarse_.erase(dirty.block);
    }
  }
  last_sent_[dirty.block] = std::chrono::steady_clock::now();
  if (has_surface) {
    with_surface_[dirty.block] = hash;
  } else {
    with_surface_.erase(dirty.block);
  }
}

void MeshStreamer::YieldToFusion(double* left_ms) {
  if (!hooks_.wait_fusion || *left_ms <= 0) return;
  const double waited_ms = hooks_.wait_fusion(static_cast<int>(std::ceil(*left_ms)));
  *left_ms -= waited_ms;
  std::lock_guard lock(mutex_);
  stats_.fusion_wait_ms += waited_ms;
}

void MeshStreamer::SendBatch(const std::vector<DirtyBlock>& batch) {
  const auto step = static_cast<size_t>(options_.sample_batch);
  double yield_left_ms = options_.fusion_yield_ms;
  for (size_t first = 0; first < batch.size(); first += step) {
    YieldToFusion(&yield_left_ms);
    std::vector<Eigen::Vector3i> blocks;
    for (size_t i = first; i < std::min(batch.size(), first + step); ++i)
      blocks.push_back(batch[i].block);
    Stopwatch watch;
    const std::vector<map::BlockSamples> samples = hooks_.sample(blocks);
    {
      std::lock_guard lock(mutex_);
      stats_.sample_ms += watch.ElapsedMs();
    }
    for (size_t k = 0; k < blocks.size() && k < samples.size(); ++k) {
      if (samples[k].surface_ruled_out) {
        std::lock_guard lock(mutex_);
        ++stats_.ruled_out;
      }
      if (samples[k].paged_out) {
        paged_.try_emplace(blocks[k], batch[first + k]);
        std::lock_guard lock(mutex_);
        ++stats_.paged_skips;
        stats_.blocks_paged = paged_.size();
        continue;
      }
      if (!samples[k].empty()) YieldToFusion(&yield_left_ms);
      SendBlock(batch[first + k], samples[k]);
    }
  }
}

void MeshStreamer::WaitForWork(std::unique_lock<std::mutex>& lock) {
  const auto now = std::chrono::steady_clock::now();
  auto until = now + std::chrono::milliseconds(options_.period_ms);
  if (next_resend_ > now) until = std::min(until, next_resend_);
  if (next_refine_ > now) until = std::min(until, next_refine_);
  if (!hooks_.wait_dirty) {
    cv_.wait_until(lock, until, [this] { return stop_; });
    return;
  }
  const auto ms = std::chrono::ceil<std::chrono::milliseconds>(until - now).count();
  lock.unlock();
  hooks_.wait_dirty(static_cast<int>(std::max<int64_t>(1, ms)));
  lock.lock();
}

void MeshStreamer::Loop() {
  pthread_setname_np(pthread_self(), "pb-mesher");  // in top, perf and gdb
  LowerThreadPriority(options_.nice);
  auto last = std::chrono::steady_clock::now();
  bool sent = false;
  std::unique_lock lock(mutex_);
  while (!stop_) {
    // After a batch, straight on while blocks wait and the budget lasts; else until fusion
    // changes blocks, a held-back block is due, or a period passed.
    if (sent) {
      cv_.wait_for(lock, std::chrono::milliseconds(1), [this] { return stop_; });
    } else {
      WaitForWork(lock);
    }
    if (stop_) break;
    TakeChangesLocked();
    if (!coarse_.empty()) QueueRefinesLocked();
    const auto now = std::chrono::steady_clock::now();
    if (!paged_.empty() && now >= paged_retry_) {  // blocks on disk: look again
      paged_retry_ = now + std::chrono::seconds(1);
      for (const auto& [block, dirty] : paged_) pending_.try_emplace(block, dirty);
      paged_.clear();
      stats_.blocks_paged = 0;
    }
    // At most one copy batch at a time: the cost per block is a mean over cheap blocks (ruled
    // out uncopied) and costly ones, so a budget in blocks may hold far more work than its CPU
    // time; in small batches the budget is checked again soon, and the order follows new changes.
    const size_t budget = std::min(BatchBudget(std::chrono::duration<double>(now - last).count()),
                                   static_cast<size_t>(options_.sample_batch));
    last = now;
    sent = budget > 0 && !pending_.empty();
    if (!sent) continue;
    lock.unlock();
    const std::vector<Eigen::Vector3d> members_W = hooks_.member_positions();
    lock.lock();
    const std::vector<DirtyBlock> batch = NextBatchLocked(budget, members_W);
    sent = !batch.empty();
    if (!sent) continue;
    busy_ = true;
    lock.unlock();
    const double cpu_start_ms = ThreadCpuMs();
    SendBatch(batch);
    const double cpu_ms = ThreadCpuMs() - cpu_start_ms;
    cpu_tokens_ms_ -= cpu_ms;
    block_tokens_ -= static_cast<double>(batch.size());
    cpu_ms_per_block_ = 0.7 * cpu_ms_per_block_ + 0.3 * cpu_ms / static_cast<double>(batch.size());
    lock.lock();
    stats_.cpu_ms += cpu_ms;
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
    if (pending_.empty() && !busy_ && coarse_.empty()) return true;
    cv_.wait_until(
        lock, std::min(deadline, std::chrono::steady_clock::now() + std::chrono::milliseconds(20)));
  }
  return false;
}

MeshStreamerStats MeshStreamer::Stats() const {
  const std::map<std::string, DurationSummary> latency = latency_.Summaries();
  std::lock_guard lock(mutex_);
  MeshStreamerStats stats = stats_;
  stats.blocks_pending = pending_.size();
  if (auto it = latency.find("picked"); it != latency.end()) stats.changed_to_picked = it->second;
  if (auto it = latency.find("published"); it != latency.end())
    stats.changed_to_published = it->second;
  if (auto it = latency.find("refined"); it != latency.end()) stats.coarse_to_refined = it->second;
  return stats;
}

}  // namespace paintbrush::mesh
