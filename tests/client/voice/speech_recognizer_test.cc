// Recognition of speech synthesised with espeak-ng, through the real PocketSphinx models.
#include "client/voice/speech_recognizer.h"

#include <gtest/gtest.h>

#include "client/commands.h"
#include "client/voice/speech_synthesizer.h"

namespace paintbrush::client::voice {
namespace {

class SpeechRecognizerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto synthesizer = SpeechSynthesizer::Create();
    ASSERT_TRUE(synthesizer.ok()) << synthesizer.status().ToString();
    synthesizer_ = std::move(synthesizer).value();
  }

  std::unique_ptr<SpeechRecognizer> Recognizer(const std::vector<std::string>& classes) {
    auto recognizer = SpeechRecognizer::Create({}, classes);
    EXPECT_TRUE(recognizer.ok()) << recognizer.status().ToString();
    return recognizer.ok() ? std::move(recognizer).value() : nullptr;
  }

  // The sentence with pauses either side, as a user says it.
  Audio Say(const std::string& sentence) {
    Result<Audio> speech = synthesizer_->Synthesize(sentence, SpeechVoice{});
    EXPECT_TRUE(speech.ok()) << speech.status().ToString();
    Audio audio = Silence(0.3, synthesizer_->SampleRate());
    if (speech.ok()) Append(*speech, &audio);
    Append(Silence(0.3, synthesizer_->SampleRate()), &audio);
    return audio;
  }

  std::unique_ptr<SpeechSynthesizer> synthesizer_;
};

TEST_F(SpeechRecognizerTest, SpokenLabelTreeBecomesTheLabelCommand) {
  auto recognizer = Recognizer({"tree", "door", "car"});
  ASSERT_NE(recognizer, nullptr);
  const Recognition heard = recognizer->Recognize(Say("label tree"));
  ASSERT_TRUE(heard.accepted) << heard.words << ": " << heard.rejected_because;
  // The same message `--command "label tree"` sends.
  const Result<proto::Command> command = ParseTextCommand(heard.request.command_text);
  ASSERT_TRUE(command.ok()) << command.status().ToString();
  ASSERT_TRUE(command->has_label());
  EXPECT_EQ(command->label().class_name(), "tree");
  EXPECT_EQ(command->SerializeAsString(), ParseTextCommand("label tree")->SerializeAsString());
  EXPECT_GT(heard.audio_s, 0.8);
}

TEST_F(SpeechRecognizerTest, AClassCreatedAMomentAgoIsRecognised) {
  auto recognizer = Recognizer({"tree", "door", "car"});
  ASSERT_NE(recognizer, nullptr);
  const Recognition before = recognizer->Recognize(Say("label bench"));
  EXPECT_FALSE(before.accepted && before.request.label_class == "bench");
  ASSERT_TRUE(recognizer->AddClass("bench").ok());
  const Recognition after = recognizer->Recognize(Say("label bench"));
  ASSERT_TRUE(after.accepted) << after.words << ": " << after.rejected_because;
  EXPECT_EQ(after.request.label_class, "bench");
  EXPECT_EQ(after.request.command_text, "label bench");
}

TEST_F(SpeechRecognizerTest, SilenceAndNoiseGiveNoCommand) {
  auto recognizer = Recognizer({"tree", "door", "car"});
  ASSERT_NE(recognizer, nullptr);
  const Recognition silence = recognizer->Recognize(Silence(2.0, 16000));
  EXPECT_FALSE(silence.accepted) << silence.words;
  EXPECT_FALSE(silence.rejected_because.empty());
  std::mt19937 random(5);
  for (const bool pink : {false, true}) {
    const Audio noise = Noise(2.0, 16000, 0.05, pink, &random);
    const Recognition heard = recognizer->Recognize(noise);
    EXPECT_FALSE(heard.accepted) << (pink ? "pink: " : "white: ") << heard.words << " "
                                 << heard.confidence;
    for (const Recognition& r : recognizer->RecognizeRecording(noise)) {
      EXPECT_FALSE(r.accepted) << r.words;
    }
  }
}

TEST_F(SpeechRecognizerTest, OutOfGrammarSpeechGivesNoCommand) {
  auto recognizer = Recognizer({"tree", "door", "car", "bus_stop"});
  ASSERT_NE(recognizer, nullptr);
  // What a person near the glasses may say that is no command; the grammar's best path for some
  // of them is a command, which the confidence must refuse.
  int refused_by_confidence = 0;
  for (const char* sentence : {"the weather is nice today", "I would like a cup of tea",
                               "what a lovely garden", "take a picture"}) {
    const Recognition heard = recognizer->Recognize(Say(sentence));
    EXPECT_FALSE(heard.accepted) << sentence << " accepted as " << heard.words << " ("
                                 << heard.confidence << ")";
    EXPECT_FALSE(heard.rejected_because.empty()) << sentence;
    refused_by_confidence += !heard.words.empty();
  }
  EXPECT_GE(refused_by_confidence, 1);
}

TEST_F(SpeechRecognizerTest, NearMissesAreRefusedByTheOpenDecoder) {
  RecognizerConfig config;
  config.language_model = kEnglishLanguageModel;
  auto created = SpeechRecognizer::Create(config, {"tree", "door", "car", "bus_stop"});
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  auto recognizer = std::move(created).value();
  // Commands with words around them: the grammar's path fits them well, the open decoder hears
  // the extra words.
  for (const char* sentence : {"label the tree over there", "test the microphone"}) {
    const Recognition heard = recognizer->Recognize(Say(sentence));
    EXPECT_FALSE(heard.accepted) << sentence << " accepted as " << heard.words << " (open \""
                                 << heard.open_words << "\", " << heard.open_disagreement << ")";
    EXPECT_FALSE(heard.rejected_because.empty()) << sentence;
  }
  // The command itself passes the second opinion.
  const Recognition command = recognizer->Recognize(Say("highlight car"));
  ASSERT_TRUE(command.accepted) << command.words << ": " << command.rejected_because;
  EXPECT_GE(command.open_disagreement, 0);
  EXPECT_LE(command.open_disagreement, RecognizerConfig{}.max_open_disagreement);
  EXPECT_FALSE(command.open_words.empty());
}

TEST_F(SpeechRecognizerTest, AMissingLanguageModelIsUnavailable) {
  RecognizerConfig config;
  config.language_model = "/nonexistent/en-us.lm.bin";
  auto recognizer = SpeechRecognizer::Create(config, {"tree"});
  ASSERT_FALSE(recognizer.ok());
  EXPECT_EQ(recognizer.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(recognizer.status().message().find("en-us.lm.bin"), std::string::npos);
}

TEST_F(SpeechRecognizerTest, ARecordingIsCutIntoItsCommands) {
  auto recognizer = Recognizer({"tree", "door", "car"});
  ASSERT_NE(recognizer, nullptr);
  Audio recording = Say("train");
  Append(Silence(0.5, recording.sample_rate), &recording);
  Append(Say("label tree"), &recording);
  const std::vector<Recognition> heard = recognizer->RecognizeRecording(recording);
  ASSERT_EQ(heard.size(), 2u);
  ASSERT_TRUE(heard[0].accepted) << heard[0].words << ": " << heard[0].rejected_because;
  EXPECT_EQ(ParseTextCommand(heard[0].request.command_text)->mode().mode(), proto::TRAIN);
  ASSERT_TRUE(heard[1].accepted) << heard[1].words << ": " << heard[1].rejected_because;
  EXPECT_EQ(heard[1].request.label_class, "tree");
}

TEST_F(SpeechRecognizerTest, AnUnpronounceableClassIsRefused) {
  auto recognizer = Recognizer({"tree"});
  ASSERT_NE(recognizer, nullptr);
  const Status s = recognizer->AddClass("qzxv");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("qzxv"), std::string::npos) << s.message();
  EXPECT_EQ(recognizer->grammar().class_names().size(), 1u);
}

}  // namespace
}  // namespace paintbrush::client::voice
