// The instance gate: its token rule on a clock of the test's own, and inside Cyclone between two
// participants of one process (DDS domain 26).
#include "common/transport/instance_gate.h"

#include <gtest/gtest.h>

#include <chrono>
#include <set>
#include <string>
#include <vector>

namespace paintbrush::transport {
namespace {

using Clock = InstanceGate::Clock;
using std::chrono::milliseconds;

constexpr int kDomain = 26;
const std::string kLoopbackConfig = PAINTBRUSH_SOURCE_DIR "/deploy/cyclonedds-loopback.xml";
constexpr MessageKind kGated[] = {MessageKind::kCommand};

std::unique_ptr<Participant> MakeParticipant() {
  auto participant = Participant::Create(kDomain, kLoopbackConfig);
  EXPECT_TRUE(participant.ok()) << participant.status().ToString();
  return participant.ok() ? std::move(participant).value() : nullptr;
}

std::unique_ptr<InstanceGate> MakeGate(const Participant& participant,
                                       const InstanceGateOptions& options) {
  auto gate = InstanceGate::Install(participant, kGated, options);
  EXPECT_TRUE(gate.ok()) << gate.status().ToString();
  return gate.ok() ? std::move(gate).value() : nullptr;
}

TEST(InstanceGate, EachWriterBringsNewKeysWithinItsBudgetAndKnownKeysAlwaysPass) {
  auto participant = MakeParticipant();
  ASSERT_NE(participant, nullptr);
  auto gate = MakeGate(*participant, {/*new_keys_per_s_per_writer=*/2, /*burst=*/3,
                                      /*forget_after_s=*/10});
  ASSERT_NE(gate, nullptr);
  const Clock::time_point t0 = Clock::now();
  // Writer 100: a burst of three new keys, then nothing new until it earns a token.
  EXPECT_TRUE(gate->Admit(1, 100, t0));
  EXPECT_TRUE(gate->Admit(2, 100, t0));
  EXPECT_TRUE(gate->Admit(3, 100, t0));
  EXPECT_FALSE(gate->Admit(4, 100, t0));
  EXPECT_FALSE(gate->Admit(5, 100, t0 + milliseconds(100)));
  // Known keys pass however often they come, from any writer.
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(gate->Admit(1 + i % 3, 100, t0 + milliseconds(200)));
  EXPECT_TRUE(gate->Admit(2, 200, t0 + milliseconds(200)));
  // Another writer has a budget of its own.
  EXPECT_TRUE(gate->Admit(6, 200, t0 + milliseconds(200)));
  // Half a second earns writer 100 one token.
  EXPECT_TRUE(gate->Admit(4, 100, t0 + milliseconds(500)));
  EXPECT_FALSE(gate->Admit(5, 100, t0 + milliseconds(600)));
  EXPECT_EQ(gate->refused(), 3u);
  EXPECT_EQ(gate->known_keys(), 5u);
  // Keys unseen for forget_after_s are forgotten and must pass again.
  const Clock::time_point later = t0 + std::chrono::seconds(12);
  EXPECT_TRUE(gate->Admit(7, 300, later));  // prunes
  EXPECT_EQ(gate->known_keys(), 1u);
  EXPECT_TRUE(gate->Admit(1, 100, later));  // a full bucket again
}

TEST(InstanceGate, RejectsOptionsWithoutABudget) {
  auto participant = MakeParticipant();
  ASSERT_NE(participant, nullptr);
  EXPECT_EQ(InstanceGate::Install(*participant, kGated, {0, 3, 10}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(InstanceGate::Install(*participant, kGated, {2, 0.5, 10}).status().code(),
            StatusCode::kInvalidArgument);
}

// Over DDS: a writer sending under 60 new client ids gets the burst's few through, the rest are
// dropped inside Cyclone and counted, and a key that passed keeps every later message (commands
// are keep-all, so nothing else drops them).
TEST(InstanceGate, DdsDropsAFloodOfNewKeysAndKeepsAdmittedOnes) {
  auto server = MakeParticipant();
  auto client = MakeParticipant();
  ASSERT_NE(server, nullptr);
  ASSERT_NE(client, nullptr);
  auto gate = MakeGate(*server, {/*new_keys_per_s_per_writer=*/0.5, /*burst=*/3,
                                 /*forget_after_s=*/60});
  ASSERT_NE(gate, nullptr);
  auto reader = EnvelopeReader::Create(*server, MessageKind::kCommand);
  auto writer = EnvelopeWriter::Create(*client, MessageKind::kCommand);
  ASSERT_TRUE(reader.ok() && writer.ok());
  ASSERT_TRUE((*writer)->WaitForReaders(1, 10.0));
  ASSERT_TRUE((*reader)->WaitForWriters(1, 10.0));
  const auto write = [&](const std::string& id, uint64_t seq) {
    Envelope e;
    e.session_id = "gate";
    e.client_id = id;
    e.seq = seq;
    e.kind = static_cast<int32_t>(MessageKind::kCommand);
    e.payload = "x";
    ASSERT_TRUE((*writer)->Write(e).ok());
  };
  uint64_t seq = 0;
  for (int i = 0; i < 60; ++i) write("flood-" + std::to_string(i), ++seq);
  for (int i = 0; i < 20; ++i) write("flood-0", ++seq);

  std::set<std::string> ids;
  int of_first = 0;
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(10);
  while (of_first < 21 && Clock::now() < deadline) {
    (*reader)->WaitForData(0.2);
    for (const Envelope& e : (*reader)->Take()) {
      ids.insert(e.client_id);
      of_first += e.client_id == "flood-0";
    }
  }
  EXPECT_EQ(of_first, 21);
  EXPECT_GE(ids.size(), 3u);
  EXPECT_LE(ids.size(), 5u);  // the burst, and what the test's own time earned
  EXPECT_EQ(gate->refused(), 60u - ids.size());
}

}  // namespace
}  // namespace paintbrush::transport
