// Bench suite "mesh": the map's mesh blocks on the street walk as the product sees it: the glasses'
// own stereo depth and VO poses (tests/bench/glasses_walk.h, seed 1, 640×480), its first
// kWalkFrames frames fed at 15 Hz into a real MapServer configured for the rig, with its DDS side
// on loopback, a viewer subscribed from the start. Once without meshing (the mapper's fuse p95
// alone), then with it (live latency and bandwidth, and where the mesher's time goes); then a
// late viewer's sync time, and every block of the final map meshed and encoded again to time it,
// weigh Draco against binary PLY, check the decoded vertices and measure the mesh against the
// TSDF's zero crossing in the block's samples.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>
#include <unordered_map>

#include <openvdb/openvdb.h>
#include <openvdb/tools/VolumeToMesh.h>

#include "client/viewer/map_subscriber.h"
#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "server/dds_frontend.h"
#include "server/map_server.h"
#include "server/mesh/draco_block.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/glasses_walk.h"
#include "tests/bench/percentile.h"

namespace paintbrush::bench {
namespace {

constexpr int kWalkFrames = 300;  // 20 s of the walk
constexpr double kRateHz = 15;
constexpr int kDomain = 203;

proto::ServerOptions WalkServerOptions(const GlassesWalk& walk, bool mesh) {
  proto::ServerOptions options = server::DefaultServerOptions();
  options.mutable_transport()->set_domain_id(kDomain);
  options.set_max_frames_per_s_per_client(0);
  options.mutable_mesh()->set_enabled(mesh);
  map::TsdfMapOptions rig;
  ConfigureForWalk(walk, &rig);
  options.mutable_map()->set_depth_sigma_per_m2(rig.depth_sigma_per_m2);
  options.mutable_map()->set_carve_free_space(rig.carve_free_space);
  return options;
}

// The walk's frames as the client sends them (lost frames left out), read once so that reading
// the cache does not weigh on the fuse timings.
Result<std::vector<proto::DepthFrame>> WalkFrames(const GlassesWalk& walk) {
  std::vector<proto::DepthFrame> frames;
  for (int i = 0; i < std::min(kWalkFrames, walk.size()); ++i) {
    Result<GlassesWalkFrame> frame = walk.Frame(i);
    if (!frame.ok()) return frame.status();
    if (!frame->lost) frames.push_back(FrameToProto(frame->frame, {}));
  }
  return frames;
}

// Feeds the walk at 15 Hz; the server's fuse p95 in ms.
Result<double> FeedWalk(const std::vector<proto::DepthFrame>& walk, server::MapServer* server) {
  const server::ClientKey helper{"walk", "helper"};
  auto next = std::chrono::steady_clock::now();
  for (const proto::DepthFrame& frame : walk) {
    const FrameReply reply = server->SubmitFrame(helper, frame);
    if (!reply.status.ok()) return reply.status;
    next += std::chrono::microseconds(static_cast<int64_t>(1e6 / kRateHz));
    std::this_thread::sleep_until(next);
  }
  const proto::ServerStats stats = server->Stats();
  for (const proto::StageTiming& t : stats.timings()) {
    if (t.stage() == "fuse") return t.p95_ms();
  }
  return Status(StatusCode::kInternal, "no fuse timings");
}

// Trilinear SDF of a block's samples at a world point; nullopt outside the samples.
std::optional<float> SampleSdf(const map::BlockSamples& s, const Eigen::Vector3f& p_W) {
  const Eigen::Vector3f g =
      p_W / static_cast<float>(s.voxel_size_m) - s.first_sample().cast<float>();
  const Eigen::Vector3f base = g.array().floor();
  const Eigen::Vector3i b = base.cast<int>();
  if ((b.array() < 0).any() || (b.array() >= s.dim() - 1).any()) return std::nullopt;
  const Eigen::Vector3f f = g - base;
  float value = 0;
  for (int c = 0; c < 8; ++c) {
    const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
    const size_t i = s.Index(b.x() + dx, b.y() + dy, b.z() + dz);
    if (!(s.weight[i] > 0)) return std::nullopt;
    value +=
        s.sdf_m[i] * (dx ? f.x() : 1 - f.x()) * (dy ? f.y() : 1 - f.y()) * (dz ? f.z() : 1 - f.z());
  }
  return value;
}

// Nearest-vertex lookups in a hash of voxel cells.
class VertexHash {
 public:
  VertexHash(const mesh::BlockMesh& mesh, float cell) : mesh_(mesh), cell_(cell) {
    for (size_t i = 0; i < mesh.vertex_count(); ++i) cells_[Key(mesh.positions_W[i])].push_back(i);
  }
  // Distance to the nearest vertex within one cell around p (infinity when none).
  float Nearest(const Eigen::Vector3f& p) const {
    float best = std::numeric_limits<float>::infinity();
    const Eigen::Vector3i c = (p / cell_).array().floor().cast<int>();
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = cells_.find(Pack(c + Eigen::Vector3i(dx, dy, dz)));
          if (it == cells_.end()) continue;
          for (size_t i : it->second) best = std::min(best, (mesh_.positions_W[i] - p).norm());
        }
    return best;
  }

 private:
  static uint64_t Pack(const Eigen::Vector3i& c) {
    return (static_cast<uint64_t>(c.x() + (1 << 20)) << 42) |
           (static_cast<uint64_t>(c.y() + (1 << 20)) << 21) |
           static_cast<uint64_t>(c.z() + (1 << 20));
  }
  uint64_t Key(const Eigen::Vector3f& p) const {
    return Pack((p / cell_).array().floor().cast<int>());
  }
  const mesh::BlockMesh& mesh_;
  const float cell_;
  std::unordered_map<uint64_t, std::vector<size_t>> cells_;
};

// A mesh against the samples' zero crossing, both ways, summed over blocks.
struct Chamfer {
  double mesh_to_sdf_m = 0, crossings_to_mesh_m = 0;
  size_t vertices = 0, crossings = 0;
  double Cm() const {
    return 50.0 * (mesh_to_sdf_m / std::max<size_t>(1, vertices) +
                   crossings_to_mesh_m / std::max<size_t>(1, crossings));
  }
};

struct BlockFigures {
  std::vector<double> block_ms, sample_ms;
  std::vector<double> nets_ms, vdb_ms;  // the meshing alone: our surface nets, OpenVDB's
  Chamfer nets, vdb;
  double raw_bytes = 0, draco_bytes = 0, max_error_voxels = 0;
  size_t blocks = 0;
};

// Zero crossings of the samples' x, y and z edges inside the block, as points.
std::vector<Eigen::Vector3f> Crossings(const map::BlockSamples& s) {
  std::vector<Eigen::Vector3f> out;
  const float voxel = static_cast<float>(s.voxel_size_m);
  for (int x = 1; x <= s.block_voxels; ++x)
    for (int y = 1; y <= s.block_voxels; ++y)
      for (int z = 1; z <= s.block_voxels; ++z) {
        const size_t i = s.Index(x, y, z);
        if (!(s.weight[i] >= 1)) continue;
        for (int axis = 0; axis < 3; ++axis) {
          Eigen::Vector3i q(x, y, z);
          ++q[axis];
          const size_t j = s.Index(q.x(), q.y(), q.z());
          const float a = s.sdf_m[i], b = s.sdf_m[j];
          if (!(s.weight[j] >= 1) || (a < 0) == (b < 0) || std::abs(a - b) > 2 * voxel) continue;
          Eigen::Vector3f p = (s.first_sample() + Eigen::Vector3i(x, y, z)).cast<float>();
          p[axis] += a / (a - b);
          out.push_back(p * voxel);
        }
      }
  return out;
}

// Adds a mesh's distances to the samples' zero crossing (both ways) to `c`.
void AddChamfer(const map::BlockSamples& samples, const mesh::BlockMesh& mesh, Chamfer* c) {
  const VertexHash hash(mesh, static_cast<float>(samples.voxel_size_m));
  for (const Eigen::Vector3f& p : mesh.positions_W) {
    if (std::optional<float> d = SampleSdf(samples, p)) {
      c->mesh_to_sdf_m += std::abs(*d);
      ++c->vertices;
    }
  }
  for (const Eigen::Vector3f& p : Crossings(samples)) {
    const float d = hash.Nearest(p);
    if (std::isfinite(d)) {
      c->crossings_to_mesh_m += d;
      ++c->crossings;
    }
  }
}

// OpenVDB's volumeToMesh on the same samples (observed voxels active, the rest background at
// the clamped distance), as a triangle mesh in the world frame (its quads split).
mesh::BlockMesh VdbMesh(const map::BlockSamples& s, float min_weight) {
  const float background = 3.5f * static_cast<float>(s.voxel_size_m);
  openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(background);
  grid->setTransform(openvdb::math::Transform::createLinearTransform(s.voxel_size_m));
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  openvdb::FloatGrid::Accessor acc = grid->getAccessor();
  const Eigen::Vector3i first = s.first_sample();
  for (int x = 0; x < s.dim(); ++x)
    for (int y = 0; y < s.dim(); ++y)
      for (int z = 0; z < s.dim(); ++z) {
        const size_t i = s.Index(x, y, z);
        if (s.weight[i] >= min_weight)
          acc.setValue(openvdb::Coord(first.x() + x, first.y() + y, first.z() + z), s.sdf_m[i]);
      }
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*grid, points, triangles, quads, 0.0);
  mesh::BlockMesh out;
  for (const openvdb::Vec3s& p : points) out.positions_W.emplace_back(p.x(), p.y(), p.z());
  for (const openvdb::Vec3I& t : triangles) out.faces.push_back({t[0], t[1], t[2]});
  for (const openvdb::Vec4I& q : quads) {
    out.faces.push_back({q[0], q[1], q[2]});
    out.faces.push_back({q[0], q[2], q[3]});
  }
  return out;
}

// Our surface nets and OpenVDB's volumeToMesh on one block: time and chamfer of the latter.
void CompareWithVdb(const map::BlockSamples& samples, const mesh::MeshingOptions& meshing,
                    BlockFigures* f) {
  Stopwatch watch;
  const mesh::BlockMesh nets = mesh::MeshBlock(samples, meshing);
  f->nets_ms.push_back(watch.ElapsedMs());
  watch.Restart();
  const mesh::BlockMesh vdb = VdbMesh(samples, static_cast<float>(meshing.min_weight));
  f->vdb_ms.push_back(watch.ElapsedMs());
  if (!nets.empty()) AddChamfer(samples, vdb, &f->vdb);
}

// Each block meshed and encoded again (timed), decoded and compared with its own mesh, and the
// mesh set against the samples' zero crossing in both directions.
Result<BlockFigures> MeasureBlocks(server::MapServer* server,
                                   const std::vector<viewer::BlockSummary>& blocks) {
  BlockFigures f;
  // As the server meshes and encodes them (its colour bits among them).
  const mesh::MeshStreamerOptions streamer =
      server::MeshStreamerOptionsFromProto(server->mesh_options());
  const mesh::MeshingOptions meshing = streamer.meshing;
  const mesh::DracoOptions draco = streamer.draco;
  for (const viewer::BlockSummary& b : blocks) {
    Stopwatch sample_watch;
    const map::BlockSamples samples = server->SampleBlock(b.block);
    f.sample_ms.push_back(sample_watch.ElapsedMs());
    CompareWithVdb(samples, meshing, &f);
    Stopwatch watch;
    Result<mesh::EncodedBlock> encoded = mesh::EncodeBlock(samples, 0, meshing, draco);
    f.block_ms.push_back(watch.ElapsedMs());
    if (!encoded.ok()) return encoded.status();
    if (encoded->draco.empty()) continue;
    ++f.blocks;
    f.raw_bytes += static_cast<double>(encoded->raw_ply_bytes);
    f.draco_bytes += static_cast<double>(encoded->draco.size());
    const mesh::BlockMesh mesh = mesh::MeshBlock(samples, meshing);
    const mesh::BlockBounds bounds =
        mesh::BoundsOfBlock(b.block, samples.block_voxels, samples.voxel_size_m);
    Result<mesh::BlockMesh> decoded = mesh::DecodeBlockMesh(
        encoded->draco, bounds, 0.5f * static_cast<float>(samples.voxel_size_m));
    if (!decoded.ok()) return decoded.status();
    const float voxel = static_cast<float>(samples.voxel_size_m);
    const VertexHash original(mesh, voxel);
    for (const Eigen::Vector3f& p : decoded->positions_W) {
      f.max_error_voxels =
          std::max(f.max_error_voxels, static_cast<double>(original.Nearest(p) / voxel));
    }
    AddChamfer(samples, mesh, &f.nets);
  }
  return f;
}

// CPU seconds this process has used (every thread): the walks' cost in the same run, which the
// other loads of a shared machine do not inflate as they inflate wall times.
double ProcessCpuS() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const auto s = [](const timeval& t) {
    return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) / 1e6;
  };
  return s(usage.ru_utime) + s(usage.ru_stime);
}

// Where the mesher's time went during the walk, per block meshed.
void ReportMesher(const mesh::MeshStreamerStats& m, double walk_s) {
  const double n = std::max<double>(1, static_cast<double>(m.blocks_meshed));
  Progress(
      "mesh: mesher took %llu changes (%.0f/s), meshed %llu blocks (%.0f/s), sent %llu, "
      "%llu pending; per block meshed %.2f ms sample, %.2f ms mesh, %.2f ms Draco, %.2f ms "
      "write; busy %.0f %% of the walk, CPU %.0f %% of a core; %llu ruled out uncopied, %llu "
      "unchanged; %.1f s waiting for fusing frames; "
      "change to pick p50 %.0f p95 %.0f ms, to publish p50 %.0f p95 %.0f ms; %llu sent coarse, "
      "%llu refined (p50 %.0f p95 %.0f ms after the coarse send)\n",
      static_cast<unsigned long long>(m.blocks_taken), static_cast<double>(m.blocks_taken) / walk_s,
      static_cast<unsigned long long>(m.blocks_meshed),
      static_cast<double>(m.blocks_meshed) / walk_s, static_cast<unsigned long long>(m.blocks_sent),
      static_cast<unsigned long long>(m.blocks_pending), m.sample_ms / n, m.mesh_ms / n,
      m.encode_ms / n, m.publish_ms / n,
      100 * (m.sample_ms + m.mesh_ms + m.encode_ms + m.publish_ms) / (1000 * walk_s),
      100 * m.cpu_ms / (1000 * walk_s), static_cast<unsigned long long>(m.ruled_out),
      static_cast<unsigned long long>(m.unchanged), m.fusion_wait_ms / 1000,
      m.changed_to_picked.median_ms, m.changed_to_picked.p95_ms, m.changed_to_published.median_ms,
      m.changed_to_published.p95_ms, static_cast<unsigned long long>(m.coarse_sent),
      static_cast<unsigned long long>(m.refined), m.coarse_to_refined.median_ms,
      m.coarse_to_refined.p95_ms);
}

Result<Metrics> RunMeshBench(const SuiteOptions&) {
  Result<std::unique_ptr<GlassesWalk>> glasses = GlassesWalk::Open(1, kWalkFrames);
  if (!glasses.ok()) return glasses.status();
  Progress("mesh: %s\n", (*glasses)->describe().c_str());
  Result<std::vector<proto::DepthFrame>> walk = WalkFrames(**glasses);
  if (!walk.ok()) return walk.status();
  double fuse_p95_alone = 0, cpu_s_alone = 0;
  {
    // The same server with its DDS side and a subscribed viewer, meshing off: the difference
    // to the second walk is the meshing alone.
    const proto::ServerOptions options = WalkServerOptions(**glasses, false);
    server::MapServer alone(options);
    auto frontend = server::DdsFrontend::Create(&alone, options);
    if (!frontend.ok()) return frontend.status();
    auto participant = transport::Participant::Create(kDomain);
    if (!participant.ok()) return participant.status();
    auto viewer = viewer::MapSubscriber::Create(**participant, "tile-0");
    if (!viewer.ok()) return viewer.status();
    const double cpu_start_s = ProcessCpuS();
    Result<double> p95 = FeedWalk(*walk, &alone);
    cpu_s_alone = ProcessCpuS() - cpu_start_s;
    if (!p95.ok()) return p95.status();
    fuse_p95_alone = *p95;
  }
  Progress("mesh: walk without meshing, fuse p95 %.2f ms\n", fuse_p95_alone);

  const proto::ServerOptions options = WalkServerOptions(**glasses, true);
  server::MapServer server(options);
  auto frontend = server::DdsFrontend::Create(&server, options);
  if (!frontend.ok()) return frontend.status();
  auto participant = transport::Participant::Create(kDomain);
  if (!participant.ok()) return participant.status();
  auto live = viewer::MapSubscriber::Create(**participant, "tile-0");
  if (!live.ok()) return live.status();
  const auto walk_start = std::chrono::steady_clock::now();
  const double cpu_start_s = ProcessCpuS();
  Result<double> fuse_p95_meshing = FeedWalk(*walk, &server);
  const double cpu_s_meshing = ProcessCpuS() - cpu_start_s;
  if (!fuse_p95_meshing.ok()) return fuse_p95_meshing.status();
  const double walk_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - walk_start).count();
  const viewer::SubscriberStats during = (*live)->Stats();
  ReportMesher((*frontend)->MeshStats(), walk_s);
  (*live)->WaitForBlocks(1, 3.0, 120.0);  // the mesher catches up
  const viewer::SubscriberStats after = (*live)->Stats();
  const mesh::MeshStreamerStats mesher = (*frontend)->MeshStats();
  Progress("mesh: walk with meshing in %.1f s, %zu blocks live\n", walk_s, after.blocks);

  const auto sync_start = std::chrono::steady_clock::now();
  auto late = viewer::MapSubscriber::Create(**participant, "tile-0");
  if (!late.ok()) return late.status();
  while ((*late)->Stats().blocks < after.blocks &&
         std::chrono::steady_clock::now() - sync_start < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const double sync_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - sync_start).count();
  Progress("mesh: late viewer: %zu blocks, %llu bytes in %.2f s\n", (*late)->Stats().blocks,
           static_cast<unsigned long long>((*late)->Stats().bytes), sync_s);

  Result<BlockFigures> f = MeasureBlocks(&server, (*live)->Blocks());
  if (!f.ok()) return f.status();
  Progress("mesh: copying a block's samples (no fusion running): median %.2f ms, p95 %.2f ms\n",
           Percentile(&f->sample_ms, 0.5), Percentile(&f->sample_ms, 0.95));
  Progress(
      "mesh: surface nets %.2f ms/block, %zu vertices, chamfer %.3f cm; OpenVDB "
      "volumeToMesh %.2f ms/block, %zu vertices, chamfer %.3f cm\n",
      Percentile(&f->nets_ms, 0.5), f->nets.vertices, f->nets.Cm(), Percentile(&f->vdb_ms, 0.5),
      f->vdb.vertices, f->vdb.Cm());
  std::vector<double> latencies = after.latencies_ms;
  return Metrics{
      {"mesh_block_ms_median", Percentile(&f->block_ms, 0.5)},
      {"mesh_block_ms_p95", Percentile(&f->block_ms, 0.95)},
      {"mesh_blocks", static_cast<double>(f->blocks)},
      {"draco_ratio", f->raw_bytes / std::max(1.0, f->draco_bytes)},
      {"draco_vertex_err_voxels_max", f->max_error_voxels},
      {"viewer_sync_s", sync_s},
      {"live_update_latency_ms_p95", Percentile(&latencies, 0.95)},
      {"bytes_per_s_live", static_cast<double>(during.bytes) / walk_s},
      {"live_coarse_percent", 100.0 * static_cast<double>(mesher.coarse_sent) /
                                  std::max(1.0, static_cast<double>(mesher.blocks_sent))},
      {"coarse_to_refined_ms_p95", mesher.coarse_to_refined.p95_ms},
      {"mesh_vs_vdb_chamfer_cm", f->nets.Cm()},
      {"surface_nets_ms_median", Percentile(&f->nets_ms, 0.5)},
      {"vdb_volume_to_mesh_ms_median", Percentile(&f->vdb_ms, 0.5)},
      {"vdb_volume_to_mesh_chamfer_cm", f->vdb.Cm()},
      {"fuse_ms_p95_without_mesh", fuse_p95_alone},
      {"fuse_ms_p95_with_mesh", *fuse_p95_meshing},
      {"fuse_p95_ratio_with_mesh", *fuse_p95_meshing / std::max(1e-9, fuse_p95_alone)},
      {"walk_cpu_s_without_mesh", cpu_s_alone},
      {"walk_cpu_s_with_mesh", cpu_s_meshing},
      {"late_viewer_blocks", static_cast<double>((*late)->Stats().blocks)},
      {"walk_frames", static_cast<double>(walk->size())},
  };
}

}  // namespace

Suite MeshBenchSuite() {
  return {"mesh",
          "mesh blocks on the first 20 s of the street walk (the glasses' stereo depth and VO) at "
          "15 Hz: per-block "
          "mesh + Draco time, ratio, vertex error, late viewer sync, live latency, bandwidth",
          {},
          RunMeshBench};
}

}  // namespace paintbrush::bench
