// Simulated datasets on disk: written by SimDatasetWriter, replayed by SimDatasetReader. Replay
// gives back every 8-bit image and number exactly, depth as whole millimetres (the replayed
// source's bytes on the wire: tests/client/sources/sim_dataset_source_test.cc).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>

#include "client/datasets/sim_dataset.h"
#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "tests/client/datasets/sim_dataset_writing.h"
#include "tests/mat_bytes.h"
#include "tests/temp_dir.h"

namespace paintbrush::client::sim {
namespace {

using paintbrush::testing::TempDir;

using paintbrush::testing::SameBytes;

using Written = paintbrush::testing::WrittenSimDataset;
using paintbrush::testing::WriteStreetDataset;

TEST(SimDatasetTest, ReplayGivesBackEveryImageAndNumber) {
  TempDir dir("sim_dataset");
  const std::string path = dir.File("street");
  const Written written = WriteStreetDataset(path, {0, 45, 46, 300});
  auto reader = SimDatasetReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  ASSERT_EQ((*reader)->size(), 4u);
  EXPECT_EQ((*reader)->manifest().world(), "street");
  EXPECT_EQ((*reader)->manifest().seed(), 4u);
  EXPECT_EQ((*reader)->manifest().classes_size(),
            static_cast<int>(written.sim->world().classes().size()));
  EXPECT_EQ((*reader)->manifest().objects_size(),
            static_cast<int>(written.sim->world().objects().size()));
  int laser_hits = 0;
  for (size_t k = 0; k < written.frames.size(); ++k) {
    const SimFrame& a = written.frames[k];
    Result<SimFrame> b = (*reader)->Frame(k);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    EXPECT_EQ(b->index, a.index);
    EXPECT_EQ(b->stamp_ns, a.stamp_ns);
    EXPECT_EQ(b->baseline_m, a.baseline_m);
    EXPECT_EQ(b->T_W_C.matrix(), a.T_W_C.matrix());  // exact: text format keeps every bit
    for (const auto& [x, y] : {std::pair{&a.left_bgr, &b->left_bgr},
                               {&a.right_bgr, &b->right_bgr},
                               {&a.ir_left, &b->ir_left},
                               {&a.ir_right, &b->ir_right},
                               {&a.class_id, &b->class_id},
                               {&a.hard_mask, &b->hard_mask}}) {
      EXPECT_TRUE(SameBytes(*x, *y)) << "frame " << a.index;
    }
    EXPECT_TRUE(SameBytes(QuantiseDepthMm(a.depth_m), b->depth_m)) << "frame " << a.index;
    // Within half a millimetre wherever the 16-bit range holds the depth.
    const cv::Mat in_range = (a.depth_m > 0) & (a.depth_m < 65.535);
    EXPECT_LE(cv::norm(a.depth_m, b->depth_m, cv::NORM_INF, in_range),
              0.0005 + 1e-5);  // + float ulps
    EXPECT_EQ(cv::countNonZero(b->depth_m > 0), cv::countNonZero(in_range));
    EXPECT_EQ(b->laser.on, a.laser.on);
    EXPECT_EQ(b->laser.hit, a.laser.hit);
    EXPECT_EQ(b->laser.stroke, a.laser.stroke);
    EXPECT_EQ(b->laser.class_id, a.laser.class_id);
    EXPECT_EQ(b->laser.point_W, a.laser.point_W);
    EXPECT_EQ(b->laser.pixel[0], a.laser.pixel[0]);
    EXPECT_EQ(b->laser.pixel[1], a.laser.pixel[1]);
    EXPECT_EQ(b->laser.visible[1], a.laser.visible[1]);
    laser_hits += a.laser.hit;
  }
  // Reading twice gives the same frames.
  EXPECT_TRUE(SameBytes((*reader)->Frame(2)->left_bgr, (*reader)->Frame(2)->left_bgr));
  EXPECT_EQ((*reader)->Frame(4).status().code(), StatusCode::kNotFound);
}

TEST(SimDatasetTest, RejectsMissingAndCorruptDatasets) {
  TempDir dir("sim_dataset_bad");
  EXPECT_EQ(SimDatasetReader::Open(dir.File("absent")).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(SimDatasetReader::Open(dir.path()).status().code(), StatusCode::kNotFound);

  const std::string path = dir.File("street");
  WriteStreetDataset(path, {0, 1});
  // A writer refuses a folder that already holds a dataset.
  Written other;
  other.sim = std::move(StreetSimulator::Create({})).value();
  EXPECT_EQ(SimDatasetWriter::Open(path, "street", 1, other.sim->world(), other.sim->rig().camera(),
                                   0.22, 15)
                .status()
                .code(),
            StatusCode::kInvalidArgument);

  // A missing image is NOT_FOUND for that frame only.
  namespace fs = std::filesystem;
  for (const auto& entry : fs::recursive_directory_iterator(path + "/left")) {
    if (entry.path().filename() == "000001.png") fs::remove(entry.path());
  }
  auto reader = SimDatasetReader::Open(path);
  ASSERT_TRUE(reader.ok());
  EXPECT_TRUE((*reader)->Frame(0).ok());
  EXPECT_FALSE((*reader)->Frame(1).ok());

  // A manifest with an unknown field is rejected with a message naming it.
  { std::ofstream(path + "/manifest.pbtxt", std::ios::app) << "\nbogus_field: 3\n"; }
  Result<std::unique_ptr<SimDatasetReader>> bad = SimDatasetReader::Open(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("bogus_field"), std::string::npos)
      << bad.status().message();
}

}  // namespace
}  // namespace paintbrush::client::sim
