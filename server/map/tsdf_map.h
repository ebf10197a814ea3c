// The server's map: a truncated signed distance field with weight and colour, and beside it the
// label layer (class id and provenance per surface voxel), stored in OpenVDB grids that share one
// transform. Fusion of depth + colour frames, raycast rendering, the surface voxels and colours
// that semantic features read, and the labels the semantic side writes (in the plain types of
// voxel_label.h). OpenVDB stays behind this facade (its headers are included only by
// server/map/*.cc and server/map/raycast/task_graph.cc).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "common/rgbd_frame.h"
#include "common/status.h"
#include "server/map/block_extract.h"
#include "server/map/voxel_label.h"

namespace paintbrush::map {

struct TsdfMapOptions {
  double voxel_size_m = 0.04;      // edge of a voxel
  double truncation_voxels = 3.5;  // half-width of the band around the surface, in voxels
  double max_depth_m = 20.0;       // readings beyond are not fused
  double min_depth_m = 0.1;        // readings nearer are not fused
  double max_weight = 64.0;        // running-average weight clamp
  int num_threads = 0;             // worker threads for fusion and raycasting; 0 = all cores
  // Depth uncertainty of a reading, as a stereo rig's grows: σz = depth_sigma_per_m2 · z² (for
  // disparity noise σd at focal length f and baseline B, σd / (f·B)). 0: every reading is fused
  // alike (measured depth with a flat error, e.g. the Kinect at room range).
  double depth_sigma_per_m2 = 0;
  // Readings at most this uncertain count fully; beyond, each counts (full_weight_sigma_m / σz)²
  // (inverse variance), and the band around it widens to band_sigmas · σz (at most twice the
  // truncation).
  double full_weight_sigma_m = 0.04;
  double band_sigmas = 2.0;
  // Readings more uncertain than this are not fused: the useful range is
  // min(max_depth_m, sqrt(max_depth_sigma_m / depth_sigma_per_m2)).
  double max_depth_sigma_m = 0.3;
  // Also fuse the leaves holding surface in front of each frame's readings (free-space carving):
  // surface that the frame sees through (a moving object gone, a stray fragment) fades.
  bool carve_free_space = false;
  // Resident-memory cap of the grids (MiB): EnforceResidentCap() writes the blocks farthest from
  // the clients to page_dir until the map fits.
  double max_resident_mib = 2048;
  // Folder of the page files; empty: a fresh folder under the system's temporary directory.
  std::string page_dir;
  // A frame with more pixels is fused at a resolution this size (its nearest depth readings, its
  // colour averaged, the intrinsics scaled): at 4 cm voxels a 640x480 frame samples a voxel with
  // several pixels to 10 m, so more pixels add cost (a 2 MPix frame's plan is 7 times as long),
  // not detail. 0: every frame at its own resolution.
  int64_t max_fusion_pixels = 640 * 480;

  double truncation_m() const { return voxel_size_m * truncation_voxels; }
  // The farthest reading fused: max_depth_m, or nearer where the uncertainty says so.
  double useful_depth_m() const;
  // INVALID_ARGUMENT naming the field when a value is out of its range.
  Status Validate() const;
};

struct RaycastOptions {
  double max_range_m = 20.0;  // farthest depth rendered
  double min_weight = 1.0;    // voxels with less accumulated weight count as unobserved
  // Place a ray's crossing from its neighbours' where they lie on one smooth surface (then
  // bracketed and refined on the field; the full march where that fails). False: march every ray.
  bool predict_from_neighbours = true;
};

// What one Fuse() call did.
struct FusionSummary {
  size_t leaves_touched = 0;    // leaf nodes (8^3 voxels) in the frame's truncation band
  size_t leaves_allocated = 0;  // of those, newly created
  size_t voxels_updated = 0;
  double allocate_ms = 0;   // finding and creating the band's leaves
  double integrate_ms = 0;  // updating their voxels
};

// How much work one Raycast() did (for benchmarks and tests of the bounds). Each ray whose
// crossing is looked for counts once, by how it was found; the others meet no surface brick or lie
// in a tile whose corner rays all miss.
struct RaycastWork {
  uint64_t rays_marched = 0;       // rays marched through the grid
  uint64_t rays_refined = 0;       // rays predicted from their neighbours, refined on the field
  uint64_t rays_interpolated = 0;  // rays predicted from their neighbours, not refined (flat tiles)
  uint64_t march_steps = 0;        // nearest-voxel samples along the marched rays
  uint64_t trilinear_samples = 0;  // trilinear evaluations placing marched and refined crossings
  uint64_t cell_fetches = 0;       // of those, the ones that had to read their 8 voxels
  double bounds_ms = 0;            // CPU time spent on the rays' depth intervals, all threads

  uint64_t rays_predicted() const { return rays_refined + rays_interpolated; }
  // Rays whose crossing was looked for, however it was found.
  uint64_t rays_searched() const { return rays_marched + rays_predicted(); }
};

// A rendered view of the surface from one pose.
struct RenderedView {
  cv::Mat shaded_bgr;  // CV_8UC3: fused colour (or grey) times Lambertian shading; black = no hit
  cv::Mat depth_m;     // CV_32FC1: depth along the optical axis; 0 = no surface
  double hit_fraction = 0;
  RaycastWork work;
};

// What paging holds where (Paging()).
struct PagingStats {
  uint64_t resident_leaves = 0;
  uint64_t paged_leaves = 0;             // leaves in page files on disk
  uint64_t paged_blocks = 0;             // page files on disk
  uint64_t refused_blocks = 0;           // blocks whose page file could not be read back
  uint64_t resident_bytes = 0;           // of every grid, labels included
  uint64_t page_outs = 0, page_ins = 0;  // blocks written and read back so far
};

struct MapStats {
  uint64_t frames_fused = 0;
  uint64_t active_voxels = 0;  // observed voxels (weight > 0)
  uint64_t leaf_nodes = 0;
  uint64_t memory_bytes = 0;  // of the three grids
};

// The bytes of one grid: its leaf nodes (voxel buffers, masks) and the rest of the tree (root
// table and internal nodes, whose child tables are allocated whole).
struct GridMemory {
  uint64_t leaves = 0;
  uint64_t leaf_bytes = 0;
  uint64_t node_bytes = 0;
  uint64_t bytes() const { return leaf_bytes + node_bytes; }
};

// Where the map's bytes go (MemoryBreakdown()): per grid, and how much of what is allocated holds
// anything a view or a later frame can use. Walks every leaf: for benchmarks and diagnostics.
struct MapMemory {
  GridMemory tsdf, weight, colour, labels;
  uint64_t allocated_voxels = 0;   // 512 per leaf of the TSDF
  uint64_t active_voxels = 0;      // observed (weight > 0)
  uint64_t low_weight_voxels = 0;  // observed with weight below 1: never rendered by default
  uint64_t empty_leaves = 0;       // leaves without an observed voxel
  uint64_t free_leaves = 0;        // leaves whose observed voxels all lie at +truncation
  uint64_t surface_leaves = 0;     // leaves holding surface (a surface brick)
  uint64_t bytes() const { return tsdf.bytes() + weight.bytes() + colour.bytes() + labels.bytes(); }
};

// A voxel on the fused surface: observed (weight ≥ 1), |TSDF| below half a voxel, and with a
// TSDF gradient. Its key is the map's voxel index, whose centre is key × voxel_size_m (note: not
// semantics::VoxelCentre, which adds half a voxel; the map's voxels are cell-centred).
struct SurfaceVoxel {
  VoxelKey key;
  Eigen::Vector3f centre_W;
  Eigen::Vector3f normal_W;  // unit; the TSDF gradient, pointing out of the surface (free space)
  Eigen::Vector3f rgb;       // fused colour in [0, 1]³ (0 where no colour was fused)
};

// Which surface voxels a view sees: centres that project into the image between min and max depth
// and, when `depth_m` (e.g. RenderedView::depth_m) is given, lie within depth_tolerance_m of it
// along the optical axis or fall on a pixel without depth (so voxels hidden behind nearer
// surfaces are left out).
struct ViewFrustum {
  PinholeCamera camera;
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  double min_depth_m = 0.1;
  double max_depth_m = 20.0;
  cv::Mat depth_m;  // CV_32FC1 of the camera's size, or empty
  double depth_tolerance_m = 0.08;
};

// One frame's fusion between TsdfMap::PlanFusion() and FinishFusion() (tsdf_map.cc).
struct FusionJob;
struct FusionJobDeleter {
  void operator()(FusionJob* job) const;
};
using FusionJobPtr = std::unique_ptr<FusionJob, FusionJobDeleter>;

// Thread safety: Fuse(), TakeDirtyLeaves() and destruction need exclusive access; Raycast(),
// Stats(), InterpolateSdf() and the other const methods may run concurrently with each other but
// not with Fuse(). The owner (the map service) enforces this with a reader/writer lock. Fuse() and
// Raycast() use up to options.num_threads workers internally, without data races: fusion changes
// the tree topology on one thread, then updates disjoint leaves in parallel.
class TsdfMap {
 public:
  explicit TsdfMap(const TsdfMapOptions& options);  // options must be valid (Validate())
  ~TsdfMap();
  TsdfMap(const TsdfMap&) = delete;
  TsdfMap& operator=(const TsdfMap&) = delete;

  // Fuses a frame that passed ValidateFrame(). Projective TSDF update of every voxel of the
  // leaves that the frame's truncation band crosses; colour is averaged near the surface. The
  // steps below in one go.
  FusionSummary Fuse(const RgbdFrame& frame);

  // The same fusion in steps, for an owner that must not hold the map exclusively for a whole
  // frame: PlanFusion() with shared access (the band's leaves, from the frame alone, and the
  // carved ones), then AllocateSlice() until it returns true, then IntegrateSlice() until it
  // returns true, each with exclusive access that may be released in between (a view then sees
  // the frame partly fused), then FinishFusion(), exclusive. A slice stops after about budget_ms
  // (<= 0: no limit). `frame` must outlive the job. One job at a time, and no PageOut between
  // its steps: the job holds the leaves it allocated.
  FusionJobPtr PlanFusion(const RgbdFrame& frame) const;
  // AllocateSlice creates leaves this many between reads of its clock. A leaf takes about a
  // microsecond, but the first leaf in a new 128-voxel block also creates the block's internal
  // node in each grid, about 0.7 ms apiece (an empty map's first frame makes dozens), so small
  // chunks keep a slice within a few nodes of its budget.
  static constexpr size_t kAllocateChunk = 32;
  bool AllocateSlice(FusionJob* job, double budget_ms);
  bool IntegrateSlice(FusionJob* job, double budget_ms);
  FusionSummary FinishFusion(FusionJob* job);

  // Renders the zero crossing seen from T_W_C: rays march only the depth interval of the surface
  // bricks they meet, skip space without leaves by whole leaves, and place the surface by
  // trilinear interpolation of the TSDF; rays between agreeing neighbours start from their
  // crossings (RaycastOptions::predict_from_neighbours). Implemented in map/raycast/, explained in
  // docs/raycaster.md.
  RenderedView Raycast(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                       const RaycastOptions& options) const;

  // Trilinearly interpolated signed distance (metres) at a world point; nullopt when any of the
  // eight surrounding voxels is unobserved.
  std::optional<float> InterpolateSdf(const Eigen::Vector3d& p_W) const;
  // Accumulated weight of the voxel nearest p_W (0 when unobserved).
  float WeightAt(const Eigen::Vector3d& p_W) const;
  // Fused colour (B, G, R) of the voxel nearest p_W; nullopt when unobserved.
  std::optional<Eigen::Vector3i> ColourAt(const Eigen::Vector3d& p_W) const;

  // Origins (voxel index coordinates) of leaves changed since the last call, then clears the set.
  std::vector<Eigen::Vector3i> TakeDirtyLeaves();
  size_t DirtyLeafCount() const;
  // Frames fused so far (the map's revision), without walking the tree as Stats() does.
  uint64_t FramesFused() const;
  // True when some block is on disk (paging), so a caller about to Raycast() needs PageInNear().
  bool HasPagedBlocks() const;

  MapStats Stats() const;
  // Where the bytes go; walks every leaf (milliseconds per million voxels). Const.
  MapMemory MemoryBreakdown() const;
  const TsdfMapOptions& options() const { return options_; }
  // Copies one mesh block's values (block_extract.h; block_voxels a multiple of 8); empty
  // vectors when no leaf of the block or its high border exists. Const, like Raycast().
  // With a `test` (block_extract.h), a block that cannot hold its surface comes back with
  // surface_ruled_out: not copied when none of its leaves holds a surface brick (exact when
  // test.within_m lies below the bricks' band, half the truncation, and test.min_weight > 0),
  // its labels not read when its samples hold no crossing.
  BlockSamples SampleBlock(const Eigen::Vector3i& block, int block_voxels,
                           const SurfaceTest& test = {}) const;

  // --- Surface voxels and their colours (surface_voxels.cc): what features and the CRF read.

  // Surface voxels (in leaf order), all of them or only those `frustum` sees. When there are more
  // than max_count, an evenly spaced subset of max_count of them (so the sample covers the view).
  std::vector<SurfaceVoxel> SurfaceVoxels(size_t max_count,
                                          const std::optional<ViewFrustum>& frustum = {}) const;
  // Surface voxels whose centres lie within radius_m of at least one of points_W, sorted by key
  // and unique. Visits only the voxels in each point's radius.
  std::vector<SurfaceVoxel> SurfaceVoxelsNear(std::span<const Eigen::Vector3f> points_W,
                                              float radius_m) const;
  // Fused colour in [0, 1]³ at each of points_W (rgb[i]; found[i] false where there is none):
  // with `trilinear`, the blend of the coloured voxels among the eight around the point, else the
  // nearest voxel's colour. One grid accessor serves the whole batch (the points of a feature
  // patch mostly share a leaf, whose path it caches).
  void ColoursAt(std::span<const Eigen::Vector3f> points_W, bool trilinear, Eigen::Vector3f* rgb,
                 bool* found) const;
  // The nearest voxel's fused colour at each point as 0x00RRGGBB (packed[i], left as it was where
  // found[i] is false): the bytes behind ColoursAt without `trilinear`, for callers that memoise
  // work per colour.
  void PackedColoursAt(std::span<const Eigen::Vector3f> points_W, int32_t* packed,
                       bool* found) const;

  // --- The label layer (label_grid.cc): an Int32 grid on the TSDF's transform holding class id
  // (low 16 bits) and provenance (bits 16–17) per labelled voxel. WriteLabels() needs exclusive
  // access (like Fuse()); the other label methods are const and may run concurrently.

  // Applies each label unless IncomingLabelWins says no against the voxel's current label;
  // returns how many were applied. Keys are map voxel indices (SurfaceVoxel::key).
  size_t WriteLabels(std::span<const std::pair<VoxelKey, VoxelLabel>> labels);
  // The label of each key (kNone/kNoClass where unlabelled).
  std::vector<VoxelLabel> ReadLabels(std::span<const VoxelKey> keys) const;
  // The label at each world point: the nearest labelled voxel among the 3×3×3 around the point's
  // nearest voxel (a raycast hit lies between voxels, not always nearest to a surface voxel).
  std::vector<VoxelLabel> LabelsAtPoints(std::span<const Eigen::Vector3f> points_W) const;
  // Removes every label of one provenance (e.g. stale predictions); returns how many.
  size_t ClearLabels(Provenance provenance);
  LabelCounts CountLabels() const;

  // --- Paging (paging.cc): blocks of 16^3 leaves (128^3 voxels) leave memory as one OpenVDB file
  // each (TSDF, weight, colour and labels; written to a temporary name, synced, then renamed)
  // and come back whole, bit for bit. Fuse() and WriteLabels() bring back the blocks they reach
  // by themselves; the const methods see only resident blocks, so a caller about to Raycast()
  // calls PageInNear() first. A block whose file is missing or unreadable is refused from then
  // on: neither fused, labelled nor rendered, and named by the status that reported it. All three
  // need exclusive access (as Fuse()).

  // While the grids exceed options.max_resident_mib, writes out the blocks farthest from every
  // point of keep_W (clients' recent positions), down to nine tenths of the cap so that the next
  // frames fit; never a block within keep_radius_m of a point. UNAVAILABLE naming the file when
  // one cannot be written (that block stays resident).
  Status EnforceResidentCap(std::span<const Eigen::Vector3d> keep_W, double keep_radius_m);
  // Brings back every block on disk within radius_m of p_W. The first error: NOT_FOUND or
  // UNPARSABLE_PAYLOAD naming a page file that is missing or corrupt (its block refused).
  Status PageInNear(const Eigen::Vector3d& p_W, double radius_m);
  // Resident and on-disk leaves and bytes. Walks the grids' nodes (not their voxels). Const.
  PagingStats Paging() const;

  // --- Snapshots (snapshot.cc): the map saved block by block (blocks as paging's, one file
  // each in its format) so that no step holds the map long. A copy of one block is taken with
  // shared access (const, like Raycast()) and encoded without any; restoring and holding need
  // exclusive access (as Fuse()).
  struct BlockCopy;  // one block's grids, or its page file's bytes when it is on disk

  // Keys of every block with leaves, resident or on disk (not refused ones), sorted.
  std::vector<uint64_t> SnapshotBlockKeys() const;
  // The first voxel (index coordinates) of a block of SnapshotBlockKeys(); its edge is
  // kSnapshotBlockVoxels.
  static Eigen::Vector3i SnapshotBlockOrigin(uint64_t block_key);
  static constexpr int kSnapshotBlockVoxels = 128;
  // A copy of the block (null when it has no leaves and no page file). Const.
  std::shared_ptr<const BlockCopy> CopyBlockForSnapshot(uint64_t block_key) const;
  // The copy as a block file's bytes; touches no map (call it without any lock).
  static Result<std::string> EncodeBlockCopy(const BlockCopy& copy);
  // Puts a block file's leaves into the map (replacing any there); UNPARSABLE_PAYLOAD naming
  // `name` when it is corrupt (the map unchanged).
  Status RestoreBlock(uint64_t block_key, const std::string& bytes, const std::string& name);
  // Sets the frames-fused count (the map revision) of a restored map.
  void RestoreFramesFused(uint64_t frames_fused);
  // Keeps fusion out of these blocks (hold) or lets it in again: a journal replay must not fuse
  // a frame twice into a block whose snapshot already holds it. Label writes still go in: a
  // replayed label may be newer than the block's copy, and one the copy already holds is written
  // again in the journal's order, so the last label written wins as it did live.
  void HoldBlocks(std::span<const uint64_t> block_keys, bool hold);
  // FNV-1a of every resident leaf (origin, value mask, values) of the TSDF, weight and colour
  // grids (first) and of the label grid (second), in tree order: equal maps give equal values.
  // Walks every voxel. Const.
  std::pair<uint64_t, uint64_t> ContentChecksums() const;
  // Writes the TSDF, weight, colour and label grids to one OpenVDB file (resident blocks only).
  // UNAVAILABLE naming the path. Const.
  Status ExportGrids(const std::string& path) const;

 private:
  GridMemory LabelMemory() const;  // of the label grid (label_grid.cc)
  uint64_t ResidentBytes() const;  // every grid's memUsage (paging.cc)
  // Brings back the block from disk when it is there; false when it is refused (paging.cc).
  bool BlockUsable(uint64_t block_key);
  Status PageInBlock(uint64_t block_key);
  Status PageOutBlock(uint64_t block_key, uint64_t* freed);  // *freed: bytes released
  // Drops the leaves of refused blocks from leaf_keys and brings back those on disk (Fuse()).
  void PrepareFusionLeaves(std::vector<uint64_t>* leaf_keys);
  struct Grids;       // OpenVDB grids, defined in vdb_grids.h
  struct LabelLayer;  // the label grid, defined in label_grid.cc; created by the first write
  const TsdfMapOptions options_;
  std::unique_ptr<Grids> grids_;
  std::shared_ptr<LabelLayer> labels_;  // shared_ptr: destructible where LabelLayer is incomplete
};

}  // namespace paintbrush::map
