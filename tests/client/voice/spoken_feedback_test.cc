#include "client/voice/spoken_feedback.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "client/voice/wav_io.h"

namespace paintbrush::client::voice {
namespace {

// A user at `position` facing along the world's `forward` (horizontal), camera convention.
Eigen::Isometry3d UserPose(const Eigen::Vector3d& position, const Eigen::Vector3d& forward) {
  const Eigen::Vector3d z = forward.normalized();
  const Eigen::Vector3d y(0, 0, -1);  // down: world z is up
  Eigen::Matrix3d R_W_U;
  R_W_U.col(0) = y.cross(z);
  R_W_U.col(1) = y;
  R_W_U.col(2) = z;
  Eigen::Isometry3d T_W_U = Eigen::Isometry3d::Identity();
  T_W_U.linear() = R_W_U;
  T_W_U.translation() = position;
  return T_W_U;
}

TEST(SpokenFeedbackTest, ADoorCueSaysItsDistanceAndSide) {
  const FeedbackConfig config;
  // Facing +x from (1, 2, 1.6): the door 1.41 m ahead and 1.41 m to the left (+y is left).
  const Eigen::Isometry3d T_W_U = UserPose({1, 2, 1.6}, {1, 0, 0});
  const Cue left = ObjectCue("door", {2.414, 3.414, 1.0}, T_W_U, config);
  EXPECT_EQ(left.text, "door, two metres, ahead left");
  EXPECT_EQ(left.priority, CuePriority::kObject);
  EXPECT_EQ(ObjectCue("door", {1, -3, 1.0}, T_W_U, config).text, "door, five metres, right");
  EXPECT_EQ(ObjectCue("door", {-6, 2, 1.0}, T_W_U, config).text, "door, seven metres, behind");
  const Cue near = ObjectCue("door", {2.0, 2.0, 1.0}, T_W_U, config);
  EXPECT_EQ(near.text, "careful, door, one metre, ahead");
  EXPECT_EQ(near.priority, CuePriority::kWarning);
}

TEST(SpokenFeedbackTest, DistancesAreSpokenInWords) {
  EXPECT_EQ(SpokenDistance(0.5), "less than a metre");
  EXPECT_EQ(SpokenDistance(1.2), "one metre");
  EXPECT_EQ(SpokenDistance(12.6), "thirteen metres");
  EXPECT_EQ(SpokenDistance(31), "31 metres");
}

class FeedbackTimelineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto synthesizer = SpeechSynthesizer::Create();
    ASSERT_TRUE(synthesizer.ok()) << synthesizer.status().ToString();
    synthesizer_ = std::move(synthesizer).value();
  }
  double SpokenS(const std::string& text) {
    return synthesizer_->Synthesize(text, SpeechVoice{})->DurationS();
  }
  std::unique_ptr<SpeechSynthesizer> synthesizer_;
};

TEST_F(FeedbackTimelineTest, AWarningInterruptsAndOthersWait) {
  FeedbackConfig config;
  SpokenFeedback feedback(config, synthesizer_.get());
  const Cue object{CuePriority::kObject, "bus stop, twelve metres, ahead right", "bus stop"};
  const Cue warning{CuePriority::kWarning, "careful, bin, less than a metre, ahead", "bin"};
  const Cue dot{CuePriority::kClassUnderDot, "tree", "dot tree"};
  EXPECT_EQ(*feedback.Offer(object, 1.0), CueOutcome::kSpoken);
  EXPECT_EQ(*feedback.Offer(dot, 1.2), CueOutcome::kQueued);
  EXPECT_EQ(*feedback.Offer(warning, 1.5), CueOutcome::kInterrupting);
  // The object cue is cut at 1.5 s and the warning follows at once.
  EXPECT_NEAR(feedback.Timeline().DurationS(), 1.5 + SpokenS(warning.text), 0.01);
  // A repeat of the object cue is dropped; the dot's class waits for silence.
  EXPECT_EQ(*feedback.Offer(object, 1.6), CueOutcome::kDroppedRepeat);
  feedback.Flush();
  ASSERT_EQ(feedback.Log().size(), 3u);
  EXPECT_NE(feedback.Log()[2].find(": tree"), std::string::npos) << feedback.Log()[2];
  EXPECT_NEAR(feedback.Timeline().DurationS(),
              1.5 + SpokenS(warning.text) + config.min_gap_s + SpokenS("tree"), 0.01);
  EXPECT_EQ(feedback.Offer(dot, 1.0).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(FeedbackTimelineTest, TheTimelineRoundTripsThroughAWavStream) {
  SpokenFeedback feedback(FeedbackConfig{}, synthesizer_.get());
  ASSERT_EQ(*feedback.Offer({CuePriority::kConfirmation, "tree", ""}, 0.25), CueOutcome::kSpoken);
  const Audio& timeline = feedback.Timeline();
  const std::string path = ::testing::TempDir() + "/cues.wav";
  ASSERT_TRUE(WriteWavFile(path, timeline).ok());
  Result<Audio> back = ReadWavFile(path);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->sample_rate, timeline.sample_rate);
  EXPECT_EQ(back->samples, timeline.samples);
  // The first quarter second is silence, then speech.
  EXPECT_EQ(timeline.samples[static_cast<size_t>(0.2 * timeline.sample_rate)], 0);
  EXPECT_GT(ActivePower(timeline), 1e-4);
  // A streamed WAV (data size unknown) reads to its end; a text file is refused.
  std::ifstream file(path, std::ios::binary);
  std::ostringstream contents;
  contents << file.rdbuf();
  std::string bytes = contents.str();
  ASSERT_GT(bytes.size(), 44u);
  for (int i = 40; i < 44; ++i) bytes[static_cast<size_t>(i)] = '\xff';
  std::istringstream stream(bytes);
  Result<Audio> streamed = ReadWav(stream, "stream");
  ASSERT_TRUE(streamed.ok()) << streamed.status().ToString();
  EXPECT_EQ(streamed->samples, timeline.samples);
  std::istringstream text("hello, not a wav");
  EXPECT_EQ(ReadWav(text, "text").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::client::voice
