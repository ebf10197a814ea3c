// The cues the glasses say in the client's loop, from views as the server sends them, objects at
// known positions and recognitions; spoken by the real espeak-ng.
#include "client/voice/glasses_cues.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "client/voice/wav_io.h"
#include "common/frame_codec.h"

namespace paintbrush::client::voice {
namespace {

// A user at `position` facing along the world's `forward` (horizontal), camera convention.
Eigen::Isometry3d UserPose(const Eigen::Vector3d& position, const Eigen::Vector3d& forward) {
  const Eigen::Vector3d z = forward.normalized();
  const Eigen::Vector3d y(0, 0, -1);  // down: world z is up
  Eigen::Isometry3d T_W_U = Eigen::Isometry3d::Identity();
  T_W_U.linear().col(0) = y.cross(z);
  T_W_U.linear().col(1) = y;
  T_W_U.linear().col(2) = z;
  T_W_U.translation() = position;
  return T_W_U;
}

// A view from T_W_U naming `pointed` as the class under the dot ("" none).
proto::RaycastView View(const Eigen::Isometry3d& T_W_U, const std::string& pointed) {
  proto::RaycastView view;
  *view.mutable_t_w_c() = PoseToProto(T_W_U);
  view.set_pointed_class(pointed);
  return view;
}

// The active power of the timeline between two times.
double PowerBetween(const Audio& timeline, double from_s, double to_s) {
  Audio part;
  part.sample_rate = timeline.sample_rate;
  const auto at = [&](double t_s) {
    return std::min(timeline.samples.size(), static_cast<size_t>(t_s * timeline.sample_rate));
  };
  part.samples.assign(timeline.samples.begin() + static_cast<long>(at(from_s)),
                      timeline.samples.begin() + static_cast<long>(at(to_s)));
  return part.samples.empty() ? 0.0 : ActivePower(part);
}

class GlassesCuesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto synthesizer = SpeechSynthesizer::Create();
    ASSERT_TRUE(synthesizer.ok()) << synthesizer.status().ToString();
    synthesizer_ = std::move(synthesizer).value();
    cues_ = std::make_unique<GlassesCues>(GlassesCuesConfig{}, synthesizer_.get());
  }
  int LogCount(const std::string& text) const {
    const std::vector<std::string>& log = cues_->feedback().Log();
    return static_cast<int>(std::count_if(log.begin(), log.end(), [&](const std::string& line) {
      return line.size() >= text.size() &&
             line.compare(line.size() - text.size(), text.size(), text) == 0;
    }));
  }
  std::unique_ptr<SpeechSynthesizer> synthesizer_;
  std::unique_ptr<GlassesCues> cues_;
};

TEST_F(GlassesCuesTest, ADoorAtAKnownPositionIsCuedWithItsDistanceAndSide) {
  // Facing +x from (1, 2, 1.6): the door 1.41 m ahead and 1.41 m to the left (+y is left).
  cues_->objects()->Update({{7, "door", {2.414, 3.414, 1.0}}});
  ASSERT_TRUE(cues_->OnView(View(UserPose({1, 2, 1.6}, {1, 0, 0}), ""), 2.0).ok());
  ASSERT_EQ(cues_->feedback().Log().size(), 1u);
  EXPECT_EQ(cues_->feedback().Log()[0], "t=2.00s: door, two metres, ahead left");
  EXPECT_EQ(cues_->counts().objects, 1);
  // The WAV written from the timeline: silence before the cue, speech after it.
  const std::string path = ::testing::TempDir() + "/door_cue.wav";
  ASSERT_TRUE(WriteWavFile(path, cues_->feedback().Timeline()).ok());
  Result<Audio> written = ReadWavFile(path);
  ASSERT_TRUE(written.ok()) << written.status().ToString();
  const Audio& timeline = *written;
  EXPECT_GT(timeline.DurationS(), 3.0);
  EXPECT_EQ(PowerBetween(timeline, 0.0, 1.9), 0.0);
  EXPECT_GT(PowerBetween(timeline, 2.0, timeline.DurationS()), 1e-4);
  // The same door from the next views is not cued again within the repeat interval.
  ASSERT_TRUE(cues_->OnView(View(UserPose({1, 2, 1.6}, {1, 0, 0}), ""), 4.0).ok());
  EXPECT_EQ(cues_->counts().objects, 1);
  // Turned round, the door is behind on the right; out of range, it is not cued.
  ASSERT_TRUE(cues_->OnView(View(UserPose({1, 2, 1.6}, {-1, 0, 0}), ""), 8.0).ok());
  EXPECT_EQ(cues_->feedback().Log().back(), "t=8.00s: door, two metres, behind right");
  ASSERT_TRUE(cues_->OnView(View(UserPose({20, 2, 1.6}, {1, 0, 0}), ""), 20.0).ok());
  EXPECT_EQ(cues_->counts().objects, 2);
}

TEST_F(GlassesCuesTest, TheClassUnderTheDotIsSpokenOncePerChange) {
  const Eigen::Isometry3d T_W_U = UserPose({0, 0, 1.6}, {1, 0, 0});
  double t_s = 0;
  const auto views = [&](const std::string& pointed, int n) {
    for (int i = 0; i < n; ++i, t_s += 0.2)
      ASSERT_TRUE(cues_->OnView(View(T_W_U, pointed), t_s).ok());
  };
  views("tree", 20);  // 4 s on the tree
  views("", 5);       // the dot off any labelled surface: no cue, the tree is still the last
  views("tree", 5);
  views("bus_stop", 20);
  cues_->feedback().Flush();
  EXPECT_EQ(cues_->counts().class_under_dot, 2);
  EXPECT_EQ(LogCount(": tree"), 1);
  EXPECT_EQ(LogCount(": bus stop"), 1);
  EXPECT_EQ(cues_->feedback().Log().size(), 2u);
}

TEST_F(GlassesCuesTest, ANearObstacleInterruptsAConfirmation) {
  Recognition heard;
  heard.accepted = true;
  heard.request.confirmation = "highlighting pavement and crossing";
  ASSERT_TRUE(cues_->OnRecognition(heard, 1.0).ok());
  const double confirmation_s = cues_->feedback().Timeline().DurationS();
  // A bin 0.8 m ahead while the confirmation is still being said.
  cues_->objects()->Update({{3, "bin", {0.8, 0, 1.0}}});
  ASSERT_TRUE(cues_->OnView(View(UserPose({0, 0, 1.6}, {1, 0, 0}), ""), 1.3).ok());
  ASSERT_GT(confirmation_s, 1.3);
  EXPECT_EQ(cues_->counts().warnings, 1);
  EXPECT_EQ(cues_->feedback().Log().back(), "t=1.30s: careful, bin, one metre, ahead");
  // The confirmation was cut where the warning starts.
  EXPECT_NEAR(cues_->feedback().Timeline().DurationS(),
              1.3 + synthesizer_->Synthesize("careful, bin, one metre, ahead", {})->DurationS(),
              0.01);
}

TEST_F(GlassesCuesTest, RejectionsAreCountedAndQuestionsAnswered) {
  Recognition rejected;
  rejected.words = "label tree";
  rejected.rejected_because = "a test rejection";
  ASSERT_TRUE(cues_->OnRecognition(rejected, 0.5).ok());
  EXPECT_EQ(cues_->counts().rejected, 1);
  EXPECT_EQ(cues_->feedback().Log().back(), "t=0.50s: not understood");
  // "where is the nearest door" with two doors: the nearer one.
  cues_->objects()->Update({{1, "door", {9, 0, 1}}, {2, "door", {0, 3, 1}}});
  ASSERT_TRUE(cues_->OnPose(UserPose({0, 0, 1.6}, {1, 0, 0}), 1.0).ok());
  Recognition where;
  where.accepted = true;
  where.request.kind = SpokenRequest::Kind::kWhereIsNearest;
  where.request.class_name = "door";
  ASSERT_TRUE(cues_->OnRecognition(where, 10.0).ok());
  EXPECT_EQ(cues_->feedback().Log().back(), "t=10.00s: door, three metres, left");
  where.request.class_name = "bus_stop";
  ASSERT_TRUE(cues_->OnRecognition(where, 20.0).ok());
  EXPECT_EQ(cues_->feedback().Log().back(), "t=20.00s: no bus stop known");
  EXPECT_EQ(cues_->counts().rejected, 1);
  EXPECT_EQ(cues_->counts().confirmations, 2);
}

}  // namespace
}  // namespace paintbrush::client::voice
