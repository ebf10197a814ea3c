// CommandLine: numeric options override option fields only when given, and bad values are
// errors naming the option.
#include "common/cli.h"

#include <gtest/gtest.h>

namespace paintbrush {
namespace {

TEST(CommandLineTest, OverrideNumberSetsOnlyGivenNumbersAndNamesBadOnes) {
  CommandLine cli("tool", "test");
  cli.AddOption("rate", "a rate");
  cli.AddOption("count", "a count");
  cli.AddOption("seed", "a seed");
  const char* argv[] = {"tool", "--rate", "2.5", "--count=-3", "--seed", "x1"};
  ASSERT_TRUE(cli.Parse(6, const_cast<char**>(argv)).ok());
  double rate = 0, count = 0;
  EXPECT_TRUE(cli.OverrideNumber("rate", [&](double v) { rate = v; }).ok());
  EXPECT_EQ(rate, 2.5);
  EXPECT_TRUE(cli.OverrideNumber("count", [&](double v) { count = v; }).ok());
  EXPECT_EQ(count, -3);
  count = 7;
  const Status negative = cli.OverrideNumber(
      "count", [&](double v) { count = v; }, true);
  EXPECT_EQ(negative.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(negative.message(), "--count must not be negative");
  EXPECT_EQ(count, 7);
  const Status bad = cli.OverrideNumber("seed", [](double) { FAIL() << "set on a bad value"; });
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("--seed needs a number"), std::string::npos) << bad.message();
  // Not given: nothing happens.
  CommandLine none("tool", "test");
  none.AddOption("rate", "a rate");
  const char* bare[] = {"tool"};
  ASSERT_TRUE(none.Parse(1, const_cast<char**>(bare)).ok());
  EXPECT_TRUE(none.OverrideNumber("rate", [](double) { FAIL() << "set without the option"; }).ok());
}

}  // namespace
}  // namespace paintbrush
