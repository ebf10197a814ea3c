// Dense disparity from a rectified grey stereo pair by the support-point method of Geiger et al.
// (ELAS, ACCV 2010), with the laser prior of the Semantic Paintbrush paper:
//  1. Sobel descriptors (16 bytes per pixel) on both images.
//  2. Support points on a grid: unique (best SAD < ratio · second best), left–right consistent,
//     consistent with their neighbours; plus the laser points, which replace every ordinary
//     support point inside their convex hull, and image-corner points.
//  3. Delaunay triangulation of the support points (the right image reuses it with its vertices
//     moved to u − d); each triangle's plane is the prior mean. The laser points are also
//     triangulated on their own; those triangles give the prior inside the laser hull, and each
//     connected group of them shares a RANSAC plane of its laser points.
//  4. Per pixel: minimise β·SAD − log(γ + exp(−(d − μ)² / 2σ²)) over the prior band μ ± r and the
//     support disparities near the pixel; β is lowered by β_decr in all-laser triangles and by a
//     fraction of it in triangles with one or two laser vertices.
//  5. Left–right check, small-segment removal, gap interpolation, sub-pixel refinement.
// Disparity convention as client/datasets/middlebury.h: left (u, v) matches right (u − d, v).
#pragma once

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "client/stereo/laser_prior.h"
#include "common/status.h"

namespace paintbrush::client::stereo {

struct SupportStereoOptions {
  // Disparity search range in pixels, inclusive; disp_max must be below the image width.
  int disp_min = 0;
  int disp_max = 63;

  // --- Support points ---
  int candidate_step = 5;        // grid step of the support candidates, pixels
  int support_texture = 10;      // minimum Σ|descriptor − 128| at a support candidate
  float support_ratio = 0.85f;   // uniqueness: best SAD < ratio · second best SAD
  int support_lr_threshold = 2;  // |d_left − d_right| of a support point, pixels
  // A support point needs incon_min_support neighbours within incon_window grid steps whose
  // disparity differs by at most incon_threshold.
  int incon_window = 5;
  int incon_threshold = 5;
  int incon_min_support = 5;
  // Drop a support point that has points of (nearly) its disparity on both sides, both along
  // its row and its column, within redundant_dist grid steps (they carry no new information).
  int redundant_dist = 5;
  int redundant_threshold = 1;
  bool add_corners = true;  // support points at the image corners (nearest support's disparity)

  // --- Dense matching (ELAS eq. 8) ---
  float beta = 0.02f;    // weight of the descriptor SAD
  float gamma = 3.0f;    // uniform outlier mass of the prior
  float sigma = 1.0f;    // prior standard deviation around the triangle plane, pixels
  int prior_radius = 2;  // band μ ± prior_radius searched around the plane
  int grid_size = 20;    // cells whose support disparities (±1) are also tried
  // A support point's disparities join its own cell and the cells within this many cells
  // (ELAS: 1, which tries more candidates for slightly better Middlebury figures).
  int grid_neighbourhood = 0;
  int match_texture = 1;  // minimum Σ|descriptor − 128| to match a pixel (outside laser areas)
  int lr_threshold = 2;   // dense left–right check, pixels; < 0 disables it
  // The right image (matched only for the left–right check) also tries the support
  // disparities of its grid cell; false: only the prior band (faster there).
  bool right_grid_candidates = true;

  // --- Laser prior ---
  float beta_decr = 0.015f;            // β − beta_decr in triangles of three laser vertices
  float partial_decr_fraction = 0.5f;  // β − fraction·beta_decr with one or two laser vertices
  LaserPlaneFitOptions laser_plane;
  // Laser triangles (of the laser points' own triangulation) with a longer edge are dropped, so
  // that separate strokes form separate planes.
  float laser_max_edge_px = 120;

  // --- Post-processing ---
  int speckle_size = 200;          // segments of fewer pixels are removed (0: keep all)
  float speckle_similarity = 1;    // neighbours within this disparity belong to one segment
  int ipol_gap_width = 3;          // fill row/column gaps up to this width (0: none)
  bool fill_all_gaps = true;       // then fill every remaining gap along rows with the background
  bool subpixel = true;            // parabola through the energies at d − 1, d, d + 1
  bool median = true;              // 3×3 median of the final disparities
  float filled_confidence = 0.1f;  // confidence of gap-filled pixels
  float confidence_scale = 16;     // confidence = 1 − exp(−(E₂ − E₁) / scale)

  // Empty when the options are usable, else what is wrong.
  std::string Check() const;
};

// A support point: left pixel and disparity.
struct SupportPoint {
  float u = 0, v = 0, d = 0;
  bool laser = false;
  bool corner = false;  // added at an image corner
};

struct StereoResult {
  cv::Mat disparity;                  // CV_32FC1, left image; negative = invalid
  cv::Mat confidence;                 // CV_32FC1 in [0, 1]; 0 where invalid
  std::vector<SupportPoint> support;  // as triangulated (left image)
  // Indices into support (left image): the Delaunay triangles of all support points, then
  // those of the laser points alone (which give the prior inside the laser hull).
  std::vector<std::array<int, 3>> triangles;
  std::vector<int> triangle_laser_vertices;  // 0..3 per triangle
  int laser_components = 0;                  // all-laser triangle groups with a plane
  int removed_by_laser_hull = 0;             // ordinary support points dropped
};

// Immutable after construction: Compute is thread safe and parallelises rows over OpenCV's
// threads; its result does not depend on the number of threads. Each calling thread keeps its
// scratch buffers (about 30 bytes per pixel) between calls, because fresh pages cost as much as
// the matching itself.
class SupportStereo {
 public:
  // INVALID_ARGUMENT with the options' Check() message.
  static Result<SupportStereo> Create(const SupportStereoOptions& options);

  // Disparity of the left image of a rectified pair (CV_8UC1, or CV_8UC3 BGR converted to grey).
  // INVALID_ARGUMENT for an empty image, another type, images under 16×16 or disp_max not below
  // the width; INVALID_FRAME_SIZE when the sizes differ. Laser points outside the image or
  // with a disparity outside the range are ignored.
  Result<StereoResult> Compute(const cv::Mat& left, const cv::Mat& right,
                               const LaserPrior* laser = nullptr) const;

  const SupportStereoOptions& options() const { return options_; }

 private:
  explicit SupportStereo(const SupportStereoOptions& options) : options_(options) {}
  SupportStereoOptions options_;
};

}  // namespace paintbrush::client::stereo
