// Raycast with crossings predicted from neighbouring rays (RaycastOptions::predict_from_neighbours)
// against the same raycast with every ray marched: the prediction is a shortcut to the same
// crossings, so the two images must agree (on the exact analytic room and on real 7-Scenes data).
// Flat tiles are interpolated rather than refined, to within a millimetre or two.
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "client/room_source.h"
#include "client/seven_scenes_source.h"
#include "common/options.h"
#include "server/map/tsdf_map.h"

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
};

void Compare(const TsdfMap& map, const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
             Agreement* a) {
  RaycastOptions marched_options;
  marched_options.predict_from_neighbours = false;
  const RenderedView predicted = map.Raycast(cam, T_W_C, RaycastOptions{});
  const RenderedView marched = map.Raycast(cam, T_W_C, marched_options);
  EXPECT_EQ(marched.work.rays_predicted, 0u);
  a->predicted += static_cast<int64_t>(predicted.work.rays_predicted);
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
}

std::string Describe(const Agreement& a) {
  return std::to_string(a.within_2mm) + " of " + std::to_string(a.both) + " within 2 mm, " +
         std::to_string(a.behind_cm) + " behind by > 1 cm, " + std::to_string(a.hit_or_miss) +
         " hit in one only, " + std::to_string(a.predicted) + " predicted (" +
         std::to_string(a.interpolated) + " interpolated) of " +
         std::to_string(a.pixels) + " pixels";
}

TEST(RaycastPredictionTest, AnalyticRoomAgreesWithMarchingEveryRay) {
  client::RoomSource room(client::RoomCamera(640, 480, 525), 1, 0);
  TsdfMap map(TsdfMapOptions{});
  for (int i = 0; i < 150; ++i) map.Fuse(*room.Next());
  Agreement a;
  for (int k = 0; k < 6; ++k) {
    Compare(map, room.camera(), room.trajectory().HeldOutPose(12 + 25 * k), &a);
  }
  RecordProperty("agreement", Describe(a));
  ASSERT_GT(a.both, 0.9 * a.pixels);
  EXPECT_GE(a.predicted, 0.6 * a.pixels) << Describe(a);  // the shortcuts are taken
  EXPECT_GE(a.interpolated, 0.4 * a.pixels) << Describe(a);
  EXPECT_GE(a.within_2mm, 0.999 * a.both) << Describe(a);
  EXPECT_LE(a.behind_cm, 0.0002 * a.both) << Describe(a);
  EXPECT_LE(a.hit_or_miss, 0.0002 * a.pixels) << Describe(a);
}

TEST(RaycastPredictionTest, SevenScenesAgreesWithMarchingEveryRay) {
  auto source = client::SevenScenesSource::Open(DataPath("rgbd/7scenes-chess-50"));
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
}

}  // namespace
}  // namespace paintbrush::map
