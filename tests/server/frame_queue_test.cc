// The frame queue between the frames stream and the frame workers: a client's newer frame
// replaces its waiting one, clients are served in the order their frames became ready, and no
// two frames of one client are handled at once.
#include "server/frame_queue.h"

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

namespace paintbrush::server {
namespace {

transport::Envelope Frame(const std::string& client, uint64_t seq) {
  transport::Envelope e;
  e.session_id = "walk";
  e.client_id = client;
  e.seq = seq;
  e.payload = client + std::to_string(seq);
  return e;
}

TEST(FrameQueueTest, NewerFrameOfAClientReplacesItsWaitingOne) {
  FrameQueue queue;
  EXPECT_FALSE(queue.Put(Frame("alice", 1)).has_value());
  const std::optional<transport::Envelope> replaced = queue.Put(Frame("alice", 2));
  ASSERT_TRUE(replaced.has_value());
  EXPECT_EQ(replaced->seq, 1u);
  EXPECT_EQ(queue.Waiting(), 1u);
  const std::optional<transport::Envelope> taken = queue.Take(0);
  ASSERT_TRUE(taken.has_value());
  EXPECT_EQ(taken->seq, 2u);
  EXPECT_EQ(taken->payload, "alice2");
  EXPECT_EQ(queue.Waiting(), 0u);
  EXPECT_FALSE(queue.Take(0).has_value());
}

TEST(FrameQueueTest, ClientsAreServedInTurnAndOneClientNeverTwiceAtOnce) {
  FrameQueue queue;
  queue.Put(Frame("big", 1));
  queue.Put(Frame("small", 1));
  const std::optional<transport::Envelope> first = queue.Take(0);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->client_id, "big");
  // While big's frame is handled, its next one waits, and small's goes first.
  EXPECT_FALSE(queue.Put(Frame("big", 2)).has_value());
  const std::optional<transport::Envelope> second = queue.Take(0);
  ASSERT_TRUE(second.has_value());
  EXPECT_EQ(second->client_id, "small");
  EXPECT_FALSE(queue.Take(0).has_value()) << "big's second frame must wait for its first";
  // A third from big replaces the second while the first is still being handled.
  const std::optional<transport::Envelope> replaced = queue.Put(Frame("big", 3));
  ASSERT_TRUE(replaced.has_value());
  EXPECT_EQ(replaced->seq, 2u);
  queue.Done(*first);
  const std::optional<transport::Envelope> third = queue.Take(0);
  ASSERT_TRUE(third.has_value());
  EXPECT_EQ(third->client_id, "big");
  EXPECT_EQ(third->seq, 3u);
  queue.Done(*second);
  queue.Done(*third);
  EXPECT_EQ(queue.Waiting(), 0u);
  EXPECT_FALSE(queue.Take(0).has_value());
}

TEST(FrameQueueTest, SessionAndClientIdsTogetherNameTheSlot) {
  FrameQueue queue;
  transport::Envelope a = Frame("bc", 1);
  a.session_id = "a";
  transport::Envelope b = Frame("c", 2);
  b.session_id = "ab";
  EXPECT_FALSE(queue.Put(a).has_value());
  EXPECT_FALSE(queue.Put(b).has_value()) << "(a, bc) and (ab, c) are two clients";
  EXPECT_EQ(queue.Waiting(), 2u);
}

TEST(FrameQueueTest, TakeWaitsForAFrameAndStopWakesIt) {
  FrameQueue queue;
  std::thread producer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    queue.Put(Frame("alice", 7));
  });
  const std::optional<transport::Envelope> taken = queue.Take(10);
  producer.join();
  ASSERT_TRUE(taken.has_value());
  EXPECT_EQ(taken->seq, 7u);

  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    queue.Stop();
  });
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(queue.Take(30).has_value());
  stopper.join();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(20));
  queue.Put(Frame("bob", 1));
  EXPECT_FALSE(queue.Take(0).has_value()) << "a stopped queue hands out nothing";
}

}  // namespace
}  // namespace paintbrush::server
