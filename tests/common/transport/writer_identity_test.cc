// The writer's identity on taken envelopes: Envelope::writer names the participant that wrote the
// envelope whatever ids the envelope claims, and AliveWritersOf counts only that participant's
// writers. DDS domain 185 (the tests use different topics).
#include <gtest/gtest.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "common/transport/dds_transport.h"

namespace paintbrush::transport {
namespace {

constexpr int kDomain = 185;
const std::string kLoopbackConfig = PAINTBRUSH_SOURCE_DIR "/deploy/cyclonedds-loopback.xml";

template <typename T>
std::unique_ptr<T> Unwrap(Result<std::unique_ptr<T>> result) {
  if (!result.ok()) {
    ADD_FAILURE() << result.status().ToString();
    return nullptr;
  }
  return std::move(result.value());
}

Envelope Claiming(const std::string& client_id, uint64_t seq) {
  Envelope envelope;
  envelope.session_id = "walk";
  envelope.client_id = client_id;
  envelope.seq = seq;
  envelope.kind = static_cast<int32_t>(MessageKind::kCommand);
  envelope.payload = "x";
  envelope.writer = "set by the sender, ignored";
  return envelope;
}

std::vector<Envelope> TakeAtLeast(EnvelopeReader& reader, size_t count, double timeout_s) {
  std::vector<Envelope> all;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (all.size() < count && std::chrono::steady_clock::now() < deadline) {
    reader.WaitForData(0.2);
    for (Envelope& e : reader.Take()) all.push_back(std::move(e));
  }
  return all;
}

TEST(WriterIdentity, TakenEnvelopesNameTheParticipantThatWroteThem) {
  auto server = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  auto owner = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  auto impostor = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  ASSERT_TRUE(server && owner && impostor);
  ASSERT_EQ(owner->Guid().size(), 32u);
  EXPECT_NE(owner->Guid(), impostor->Guid());
  EXPECT_NE(owner->Guid(), server->Guid());

  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kCommand));
  auto owner_writer = Unwrap(EnvelopeWriter::Create(*owner, MessageKind::kCommand));
  auto impostor_writer = Unwrap(EnvelopeWriter::Create(*impostor, MessageKind::kCommand));
  ASSERT_TRUE(reader && owner_writer && impostor_writer);
  ASSERT_TRUE(reader->WaitForWriters(2, 10.0));
  ASSERT_TRUE(owner_writer->WaitForReaders(1, 10.0) && impostor_writer->WaitForReaders(1, 10.0));

  // Both claim the same ids; only the transport tells them apart.
  ASSERT_TRUE(owner_writer->Write(Claiming("glasses-1", 1)).ok());
  ASSERT_TRUE(impostor_writer->Write(Claiming("glasses-1", 2)).ok());
  const std::vector<Envelope> taken = TakeAtLeast(*reader, 2, 10.0);
  ASSERT_EQ(taken.size(), 2u);
  for (const Envelope& e : taken) {
    EXPECT_EQ(e.client_id, "glasses-1");
    EXPECT_EQ(e.writer, e.seq == 1 ? owner->Guid() : impostor->Guid()) << "seq " << e.seq;
  }
}

TEST(WriterIdentity, AnotherParticipantsLivelyWriterDoesNotKeepAVanishedOneAlive) {
  auto client = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  auto server = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  auto forger = Unwrap(Participant::Create(kDomain, kLoopbackConfig));
  ASSERT_TRUE(client && server && forger);
  auto reader = Unwrap(EnvelopeReader::Create(*client, MessageKind::kServerStats));
  auto server_stats = Unwrap(EnvelopeWriter::Create(*server, MessageKind::kServerStats));
  auto forged_stats = Unwrap(EnvelopeWriter::Create(*forger, MessageKind::kServerStats));
  ASSERT_TRUE(reader && server_stats && forged_stats);
  ASSERT_TRUE(reader->WaitForWriters(2, 10.0));
  const std::string server_guid = server->Guid();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (reader->AliveWritersOf(server_guid) < 1 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(reader->AliveWritersOf(server_guid), 1);
  EXPECT_EQ(reader->AliveWritersOf(forger->Guid()), 1);
  EXPECT_EQ(reader->AliveWritersOf("no such participant"), 0);

  // The server's writer goes; the forger's stays alive on the same topic.
  server_stats.reset();
  while (reader->AliveWritersOf(server_guid) > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(reader->AliveWritersOf(server_guid), 0);
  EXPECT_EQ(reader->AliveWriters(), 1);
  EXPECT_EQ(reader->AliveWritersOf(forger->Guid()), 1);
}

}  // namespace
}  // namespace paintbrush::transport
