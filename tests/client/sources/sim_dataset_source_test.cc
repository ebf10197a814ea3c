// A paintbrush-sim dataset as a frame source: replayed, it sends on the wire the same bytes as
// streaming the simulation directly, and it gives the rig's pairs and the laser's class.
#include "client/sources/sim_dataset_source.h"

#include <gtest/gtest.h>

#include "client/datasets/sim_dataset.h"
#include "client/sim/street_simulator.h"
#include "client/sources/street_source.h"
#include "common/frame_codec.h"
#include "tests/client/datasets/sim_dataset_writing.h"
#include "tests/mat_bytes.h"
#include "tests/temp_dir.h"

namespace paintbrush::client::sources {
namespace {

using paintbrush::testing::SameBytes;
using paintbrush::testing::TempDir;

// The next frame as the direct pipeline streams it.
Result<RgbdFrame> NextRgbd(FrameSource& source) {
  Result<Frame> frame = source.Next();
  if (!frame.ok()) return frame.status();
  return ToRgbdFrame(*frame);
}

using Written = paintbrush::testing::WrittenSimDataset;
using paintbrush::testing::WriteStreetDataset;

TEST(SimDatasetSourceTest, ReplayedSourceSendsTheSameBytesAsTheLiveSimulation) {
  TempDir dir("sim_dataset_source");
  const std::string path = dir.File("street");
  WriteStreetDataset(path, {0, 1, 2, 3, 4});
  auto replay = SimDatasetSource::Open(path, 0, 0);
  ASSERT_TRUE(replay.ok()) << replay.status().ToString();
  StreetSource::Options options;
  options.sim.seed = 4;
  options.sim.rig.width = 320;
  options.sim.rig.height = 240;
  options.sim.rig.focal_px = 250;
  options.stereo_pairs = false;  // what the direct pipeline reads
  options.max_frames = 5;
  auto live = StreetSource::Create(options);
  ASSERT_TRUE(live.ok());
  int frames = 0;
  while ((*live)->HasNext()) {
    ASSERT_TRUE((*replay)->HasNext());
    Result<RgbdFrame> a = NextRgbd(**live), b = NextRgbd(**replay);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->T_W_C.matrix(), b->T_W_C.matrix());
    EXPECT_EQ(a->stamp_ns, b->stamp_ns);
    for (const bool png : {false, true}) {
      FrameEncoding encoding;
      encoding.colour_jpeg = false;  // lossless colour: the comparison is of the pixels sent
      encoding.depth_png = png;
      const proto::DepthFrame ma = FrameToProto(*a, encoding), mb = FrameToProto(*b, encoding);
      EXPECT_EQ(ma.SerializeAsString(), mb.SerializeAsString()) << "frame " << frames;
    }
    ++frames;
  }
  EXPECT_EQ(frames, 5);
  EXPECT_FALSE((*replay)->HasNext());
}

TEST(SimDatasetSourceTest, GivesTheRigFromTheFirstFrameOn) {
  TempDir dir("sim_dataset_rig");
  const std::string path = dir.File("street");
  const Written written = WriteStreetDataset(path, {10, 11, 12, 13});
  auto replay = SimDatasetSource::Open(path, 1, 2);
  ASSERT_TRUE(replay.ok()) << replay.status().ToString();
  EXPECT_EQ((*replay)->baseline_m(), written.frames[0].baseline_m);
  for (size_t k = 1; k < 3; ++k) {
    ASSERT_TRUE((*replay)->HasNext());
    Result<Frame> frame = (*replay)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    const sim::SimFrame& truth = written.frames[k];
    EXPECT_EQ(frame->index, truth.index);
    EXPECT_EQ(frame->baseline_m, truth.baseline_m);
    EXPECT_TRUE(SameBytes(frame->colour_bgr, truth.left_bgr));
    EXPECT_TRUE(SameBytes(frame->right_bgr, truth.right_bgr));
    EXPECT_TRUE(SameBytes(frame->ir_left, truth.ir_left));
    EXPECT_TRUE(SameBytes(frame->ir_right, truth.ir_right));
    EXPECT_EQ(frame->T_W_C_truth->matrix(), truth.T_W_C.matrix());
    EXPECT_EQ(frame->truth_laser_class, truth.laser.on && truth.laser.hit
                                            ? written.sim->world().ClassName(truth.laser.class_id)
                                            : std::string());
  }
  EXPECT_FALSE((*replay)->HasNext());
}

}  // namespace
}  // namespace paintbrush::client::sources
