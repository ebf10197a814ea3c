// Counting what the transport dropped from each sender's numbering on a stream.
#include "server/sequence_gaps.h"

#include <gtest/gtest.h>

namespace paintbrush::server {
namespace {

using Clock = SequenceGaps::Clock;

TEST(SequenceGapsTest, AJumpCountsTheMessagesBetween) {
  SequenceGaps gaps(60);
  const Clock::time_point t = Clock::now();
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 100, t), 0u);  // the first sets the numbering
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 101, t), 0u);
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 104, t), 2u);  // 102 and 103 missing
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 104, t), 0u);  // a resend
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 105, t), 0u);
}

TEST(SequenceGapsTest, SendersCountApartByWriterAndIds) {
  SequenceGaps gaps(60);
  const Clock::time_point t = Clock::now();
  gaps.Note("p1", "walk", "alice", 10, t);
  gaps.Note("p2", "walk", "alice", 500, t);  // another process under the same id
  gaps.Note("p1", "walk", "bob", 7, t);
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 11, t), 0u);
  EXPECT_EQ(gaps.Note("p2", "walk", "alice", 503, t), 2u);
  EXPECT_EQ(gaps.Note("p1", "walk", "bob", 8, t), 0u);
  EXPECT_EQ(gaps.Senders(), 3u);
}

TEST(SequenceGapsTest, ANewNumberingIsNotALoss) {
  SequenceGaps gaps(60);
  const Clock::time_point t = Clock::now();
  gaps.Note("p1", "walk", "alice", 1000, t);
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 5, t), 0u);  // went back: counts anew from 5
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 7, t), 1u);
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 7 + SequenceGaps::kMaxGap + 2, t), 0u)
      << "a jump past kMaxGap is a new numbering, so a sender cannot inflate the count";
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 7 + SequenceGaps::kMaxGap + 4, t), 1u);
}

TEST(SequenceGapsTest, SilentSendersAreForgotten) {
  SequenceGaps gaps(10);
  const Clock::time_point t = Clock::now();
  gaps.Note("p1", "walk", "alice", 1, t);
  gaps.Note("p1", "walk", "bob", 1, t);
  gaps.Note("p1", "walk", "bob", 2, t + std::chrono::seconds(8));
  EXPECT_EQ(gaps.Note("p1", "walk", "bob", 3, t + std::chrono::seconds(15)), 0u);
  EXPECT_EQ(gaps.Senders(), 1u) << "alice, silent for 15 s, is forgotten";
  EXPECT_EQ(gaps.Note("p1", "walk", "alice", 9, t + std::chrono::seconds(16)), 0u)
      << "a forgotten sender starts anew";
}

}  // namespace
}  // namespace paintbrush::server
