// Raycast with crossings predicted from neighbouring rays (RaycastOptions::predict_from_neighbours)
// against the same raycast with every ray marched: the prediction is a shortcut to the same
// crossings, so the two images must agree (on the exact analytic room and on real 7-Scenes data).
// Flat tiles are interpolated rather than refined, to within a millimetre or two. Shading depends
// on the depths around a pixel alone, so where those agree the shaded images agree too.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/datasets/seven_scenes.h"
#include "client/sim/room_sequence.h"
#include "common/options.h"
#include "server/map/tsdf_map.h"
#include "tests/workload.h"

namespace paintbrush::map {
namespace {

struct Agreement {
  int64_t both = 0;          // pixels with a hit in both images
  int64_t within_2mm = 0;    // of those, depths within 2 mm
  int64_t behind_cm = 0;     // of those, the predicted crossing more than 1 cm behind the marched
  int64_t hit_or_miss = 0;   // pixels with a hit in only one image
  int64_t predicted = 0;     // rays predicted, over all views
  int64_t interpolated = 0;  // of those, rays interpolated without sampling the field
  int64_t pixels = 0;
  // Pixels whose 3x3 neighbourhood has the same depths in both images to within 0.2 mm (misses
  // in the same places), and of those, pixels shaded more than 8 levels apart in a channel:
  // shading depends on nothing else.
  int64_t same_neighbourhood = 0;
  int64_t shade_differs = 0;
  double worst_row = 0.0;  // largest fraction of those shaded apart in one row (of 20 or more)
};

void Compare(const TsdfMap& map, const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
             Agreement* a) {
  RaycastOptions marched_options;
  marched_options.predict_from_neighbours = false;
  const RenderedView predicted = map.Raycast(cam, T_W_C, RaycastOptions{});
  const RenderedView marched = map.Raycast(cam, T_W_C, marched_options);
  EXPECT_EQ(marched.work.rays_predicted(), 0u);
  a->predicted += static_cast<int64_t>(predicted.work.rays_predicted());
  a->interpolated += static_cast<int64_t>(predicted.work.rays_interpolated);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      ++a->pixels;
      const float p = predicted.depth_m.at<float>(v, u), m = marched.depth_m.at<float>(v, u);
      if ((p > 0) != (m > 0)) {
        ++a->hit_or_miss;
        continue;
      }
      if (p <= 0) continue;
      ++a->both;
      a->within_2mm += std::abs(p - m) <= 0.002f;
      a->behind_cm += p > m + 0.01f;
    }
  }
  for (int v = 0; v < cam.height; ++v) {
    int row_checked = 0, row_differs = 0;
    for (int u = 0; u < cam.width; ++u) {
      bool same = true;
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          const int uu = u + du, vv = v + dv;
          if (uu < 0 || vv < 0 || uu >= cam.width || vv >= cam.height) continue;
          const float p = predicted.depth_m.at<float>(vv, uu);
          const float m = marched.depth_m.at<float>(vv, uu);
          same &= (p > 0) == (m > 0) && std::abs(p - m) <= 0.0002f;
        }
      }
      if (!same) continue;
      ++row_checked;
      const cv::Vec3b p = predicted.shaded_bgr.at<cv::Vec3b>(v, u),
                      m = marched.shaded_bgr.at<cv::Vec3b>(v, u);
      int worst = 0;
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(int{p[c]} - int{m[c]}));
      row_differs += worst > 8;
    }
    a->same_neighbourhood += row_checked;
    a->shade_differs += row_differs;
    if (row_checked >= 20) {
      a->worst_row = std::max(a->worst_row, static_cast<double>(row_differs) / row_checked);
    }
  }
}

std::string Describe(const Agreement& a) {
  return std::to_string(a.within_2mm) + " of " + std::to_string(a.both) + " within 2 mm, " +
         std::to_string(a.behind_cm) + " behind by > 1 cm, " + std::to_string(a.hit_or_miss) +
         " hit in one only, " + std::to_string(a.predicted) + " predicted (" +
         std::to_string(a.interpolated) + " interpolated) of " + std::to_string(a.pixels) +
         " pixels, " + std::to_string(a.shade_differs) + " of " +
         std::to_string(a.same_neighbourhood) +
         " with the same depths around shaded apart (in one row at most " +
         std::to_string(a.worst_row) + ")";
}

// Fuses `frames` frames of the analytic room seen by `fuse_cam` (by default `cam`), then compares
// the views of `cam` from `views` held-out poses, 25 apart from `first_pose`.
Agreement RoomAgreement(const PinholeCamera& cam, int frames, int views, int first_pose,
                        const PinholeCamera& fuse_cam) {
  client::sim::RoomSequence room(fuse_cam, 1);
  TsdfMap map(TsdfMapOptions{});
  for (int i = 0; i < frames; ++i) map.Fuse(*room.Next());
  Agreement a;
  for (int k = 0; k < views; ++k) {
    Compare(map, cam, room.trajectory().HeldOutPose(first_pose + 25 * k), &a);
  }
  return a;
}
Agreement RoomAgreement(const PinholeCamera& cam, int frames, int views, int first_pose) {
  return RoomAgreement(cam, frames, views, first_pose, cam);
}

// Where the depths around a pixel agree, so does its shade (and every row is shaded).
void ExpectShadesAgree(const Agreement& a) {
  EXPECT_GE(a.same_neighbourhood, 0.1 * a.pixels) << Describe(a);
  EXPECT_LE(a.shade_differs, 0.001 * a.same_neighbourhood) << Describe(a);
  EXPECT_LE(a.worst_row, 0.1) << Describe(a);
}

TEST(RaycastPredictionTest, AnalyticRoomAgreesWithMarchingEveryRay) {
  // Small workloads: fused from a quarter of the pixels (the same field of view), and a third of
  // the views.
  const PinholeCamera cam = client::sim::RoomCamera(640, 480, 525);
  const Agreement a =
      RoomAgreement(cam, 150, testing::Workload(6, 2), 12,
                    testing::Workload(cam, client::sim::RoomCamera(320, 240, 262.5)));
  RecordProperty("agreement", Describe(a));
  ASSERT_GT(a.both, 0.9 * a.pixels);
  EXPECT_GE(a.predicted, 0.6 * a.pixels) << Describe(a);  // the shortcuts are taken
  EXPECT_GE(a.interpolated, 0.4 * a.pixels) << Describe(a);
  EXPECT_GE(a.within_2mm, 0.999 * a.both) << Describe(a);
  EXPECT_LE(a.behind_cm, 0.0002 * a.both) << Describe(a);
  EXPECT_LE(a.hit_or_miss, 0.0002 * a.pixels) << Describe(a);
  ExpectShadesAgree(a);
}

// An image whose rows and columns are not whole tiles (an odd number of tile rows, the last one
// short) is filled and shaded to its borders.
TEST(RaycastPredictionTest, ImagesOfPartialTilesAgreeToTheBorder) {
  const Agreement a = RoomAgreement(client::sim::RoomCamera(203, 101, 170), 100, 4, 7);
  RecordProperty("agreement", Describe(a));
  ASSERT_GT(a.both, 0.9 * a.pixels);
  EXPECT_GE(a.predicted, 0.3 * a.pixels) << Describe(a);
  EXPECT_GE(a.within_2mm, 0.99 * a.both) << Describe(a);
  EXPECT_LE(a.hit_or_miss, 0.002 * a.pixels) << Describe(a);
  ExpectShadesAgree(a);
}

TEST(RaycastPredictionTest, SevenScenesAgreesWithMarchingEveryRay) {
  auto source = client::datasets::SevenScenesReader::Open(DataPath("rgbd/7scenes-chess-50"));
  if (!source.ok()) GTEST_SKIP() << "real data not found: " << source.status().ToString();
  TsdfMap map(TsdfMapOptions{});
  std::vector<RgbdFrame> frames;
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = (*source)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    map.Fuse(*frame);
    frames.push_back(std::move(frame).value());
  }
  Agreement a;
  for (int index : {5, 20, 35, 49}) Compare(map, frames[index].camera, frames[index].T_W_C, &a);
  RecordProperty("agreement", Describe(a));
  ASSERT_GT(a.both, 0.5 * a.pixels);
  EXPECT_GE(a.predicted, 0.6 * a.pixels) << Describe(a);
  EXPECT_GE(a.interpolated, 0.4 * a.pixels) << Describe(a);
  EXPECT_GE(a.within_2mm, 0.995 * a.both) << Describe(a);
  EXPECT_LE(a.behind_cm, 0.002 * a.both) << Describe(a);
  EXPECT_LE(a.hit_or_miss, 0.002 * a.pixels) << Describe(a);
  ExpectShadesAgree(a);
}

}  // namespace
}  // namespace paintbrush::map
