#include "client/voice/command_grammar.h"

#include <gtest/gtest.h>

#include "client/commands.h"

namespace paintbrush::client::voice {
namespace {

const std::vector<std::string> kClasses = {"tree", "bus_stop", "door", "pavement"};

TEST(CommandGrammarTest, LabelBecomesTheTextCommandsLabel) {
  const CommandGrammar grammar(kClasses);
  Result<SpokenRequest> request = grammar.Interpret("label tree");
  ASSERT_TRUE(request.ok()) << request.status().ToString();
  EXPECT_EQ(request->kind, SpokenRequest::Kind::kCommand);
  EXPECT_EQ(request->command_text, "label tree");
  EXPECT_EQ(request->label_class, "tree");
  EXPECT_EQ(request->confirmation, "tree");
}

TEST(CommandGrammarTest, SpokenClassNamesMapToTheMapsSpelling) {
  const CommandGrammar grammar(kClasses);
  Result<SpokenRequest> request = grammar.Interpret("this is a bus stop");
  ASSERT_TRUE(request.ok()) << request.status().ToString();
  const Result<proto::Command> label = ParseTextCommand(request->command_text);
  ASSERT_TRUE(label.ok()) << label.status().ToString();
  EXPECT_EQ(label->label().class_name(), "bus_stop");
  EXPECT_EQ(request->confirmation, "bus stop");
  Result<SpokenRequest> two = grammar.Interpret("highlight door and pavement");
  ASSERT_TRUE(two.ok()) << two.status().ToString();
  const Result<proto::Command> view = ParseTextCommand(two->command_text);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  ASSERT_EQ(view->view().highlight_classes_size(), 2);
  EXPECT_EQ(view->view().highlight_classes(0), "door");
  EXPECT_EQ(view->view().highlight_classes(1), "pavement");
}

TEST(CommandGrammarTest, QuestionsAndViewsAreInterpreted) {
  const CommandGrammar grammar(kClasses);
  Result<SpokenRequest> nearest = grammar.Interpret("where is the nearest door");
  ASSERT_TRUE(nearest.ok());
  EXPECT_EQ(nearest->kind, SpokenRequest::Kind::kWhereIsNearest);
  EXPECT_EQ(nearest->class_name, "door");
  EXPECT_EQ(grammar.Interpret("what is this")->kind, SpokenRequest::Kind::kWhatIsThis);
  Result<SpokenRequest> off = grammar.Interpret("highlight off");
  ASSERT_TRUE(off.ok());
  EXPECT_EQ(ParseTextCommand(off->command_text)->view().content(), proto::VIEW_CONTENT_LABELS);
  EXPECT_EQ(ParseTextCommand(grammar.Interpret("train")->command_text)->mode().mode(),
            proto::TRAIN);
  EXPECT_EQ(grammar.Interpret("train")->confirmation, "train mode");
}

TEST(CommandGrammarTest, OutsideTheGrammarIsInvalid) {
  const CommandGrammar grammar(kClasses);
  EXPECT_EQ(grammar.Interpret("label banana").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(grammar.Interpret("the weather is nice").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(grammar.Interpret("").status().code(), StatusCode::kInvalidArgument);
}

TEST(CommandGrammarTest, EverySentenceIsInterpretedAndANewClassJoins) {
  CommandGrammar grammar(kClasses);
  // Every sentence means something, and every command it stands for parses as typed text.
  for (const std::string& sentence : grammar.Sentences()) {
    Result<SpokenRequest> request = grammar.Interpret(sentence);
    ASSERT_TRUE(request.ok()) << sentence;
    if (request->kind == SpokenRequest::Kind::kCommand) {
      EXPECT_TRUE(ParseTextCommand(request->command_text).ok()) << request->command_text;
    }
  }
  EXPECT_FALSE(grammar.Interpret("label bench").ok());
  EXPECT_TRUE(grammar.AddClass("bench"));
  EXPECT_FALSE(grammar.AddClass("Bench"));  // the same spoken name
  EXPECT_EQ(grammar.Interpret("label bench")->label_class, "bench");
  EXPECT_NE(grammar.Jsgf().find("| bench;"), std::string::npos) << grammar.Jsgf();
}

}  // namespace
}  // namespace paintbrush::client::voice
