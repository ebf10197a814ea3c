// Tests of the DDS transport over the loopback profile. Every TEST uses its own DDS domain id
// (10..29, and 213) because ctest runs them as parallel processes.
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "common/options.h"
#include "common/transport/dds_transport.h"
#include "proto/status.pb.h"

namespace paintbrush::transport {
namespace {

const std::string kLoopbackConfig = PAINTBRUSH_SOURCE_DIR "/deploy/cyclonedds-loopback.xml";

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// `size` bytes of every value, NULs included, reproducible from `seed`.
std::string RandomBytes(size_t size, uint32_t seed) {
  std::mt19937 random(seed);
  std::string bytes(size, '\0');
  for (char& byte : bytes) byte = static_cast<char>(random() & 0xff);
  return bytes;
}

Envelope MakeEnvelope(const std::string& client_id, uint64_t seq, MessageKind kind,
                      std::string payload) {
  Envelope envelope;
  envelope.session_id = "session-1";
  envelope.client_id = client_id;
  envelope.seq = seq;
  envelope.stamp_ns = 1'700'000'000'000'000'000 + static_cast<int64_t>(seq);
  envelope.kind = static_cast<int32_t>(kind);
  envelope.payload = std::move(payload);
  return envelope;
}

// The value of a Result, or nullptr after recording its status as a test failure.
template <typename T>
std::unique_ptr<T> Unwrap(Result<std::unique_ptr<T>> result) {
  if (!result.ok()) {
    ADD_FAILURE() << result.status().ToString();
    return nullptr;
  }
  return std::move(result.value());
}

std::unique_ptr<Participant> MakeParticipant(int domain_id) {
  return Unwrap(Participant::Create(domain_id, kLoopbackConfig));
}

// Takes until `count` envelopes arrived or `timeout_s` passed.
std::vector<Envelope> TakeAtLeast(EnvelopeReader& reader, size_t count, double timeout_s) {
  std::vector<Envelope> all;
  const auto start = std::chrono::steady_clock::now();
  while (all.size() < count && SecondsSince(start) < timeout_s) {
    reader.WaitForData(0.2);
    for (Envelope& envelope : reader.Take()) all.push_back(std::move(envelope));
  }
  return all;
}

int ThreadCount() {
  int count = 0;
  for ([[maybe_unused]] const auto& entry :
       std::filesystem::directory_iterator("/proc/self/task")) {
    ++count;
  }
  return count;
}

// A forked child that is killed and reaped when the test ends early.
class ChildProcess {
 public:
  explicit ChildProcess(pid_t pid) : pid_(pid) {}
  ~ChildProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  // Exit code, or -1 when it did not exit normally within `timeout_s`.
  int Wait(double timeout_s) {
    const auto start = std::chrono::steady_clock::now();
    int status = 0;
    while (SecondsSince(start) < timeout_s) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = 0;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }
  void Kill() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = 0;
  }

 private:
  pid_t pid_;
};

TEST(TransportKinds, NamesAndStreams) {
  EXPECT_TRUE(IsKnownKind(1));
  EXPECT_TRUE(IsKnownKind(6));
  EXPECT_TRUE(IsKnownKind(7));
  EXPECT_TRUE(IsKnownKind(8));
  EXPECT_TRUE(IsKnownKind(10));  // the objects stream, the last kind
  EXPECT_FALSE(IsKnownKind(0));
  EXPECT_FALSE(IsKnownKind(11));
  EXPECT_FALSE(IsKnownKind(-1));
  EXPECT_STREQ(KindName(MessageKind::kDepthFrame), "DEPTH_FRAME");
  EXPECT_STREQ(KindName(MessageKind::kCommand), "COMMAND");
  EXPECT_STREQ(KindName(static_cast<MessageKind>(99)), "UNKNOWN");
  EXPECT_STREQ(TopicName(MessageKind::kDepthFrame), "pb_frames");
  EXPECT_STREQ(TopicName(MessageKind::kServerStats), "pb_server_stats");
  EXPECT_STREQ(TopicName(MessageKind::kRaycastView), "pb_views");
  EXPECT_STREQ(TopicName(MessageKind::kCommand), "pb_commands");
}

// The QoS the rest of the system relies on, row by row of the stream table.
TEST(TransportKinds, StreamTableQos) {
  EXPECT_EQ(StreamOf(MessageKind::kCommand).keep_last, kKeepAll);  // never dropped
  EXPECT_EQ(StreamOf(MessageKind::kDepthFrame).keep_last, 2);      // latest frames win
  EXPECT_EQ(StreamOf(MessageKind::kRaycastView).keep_last, 1);     // newest view only
  EXPECT_EQ(StreamOf(MessageKind::kServerStats).durability, Durability::kTransientLocal);
  EXPECT_EQ(StreamOf(MessageKind::kServerStats).lease_s, kServerStatsLeaseS);
  EXPECT_EQ(StreamOf(MessageKind::kStatus).audience, Audience::kOneClient);
  // Their writers come after the client's readers: a late reader gets what was written first.
  EXPECT_EQ(StreamOf(MessageKind::kStatus).durability, Durability::kTransientLocal);
  EXPECT_EQ(StreamOf(MessageKind::kRaycastView).durability, Durability::kTransientLocal);
  EXPECT_EQ(StreamOf(MessageKind::kServerStats).audience, Audience::kEveryClient);
  for (const StreamSpec& stream : kStreams) {
    EXPECT_EQ(stream.reliability, Reliability::kReliable) << stream.topic;
    EXPECT_EQ(stream.audience == Audience::kServer,
              stream.kind == MessageKind::kDepthFrame || stream.kind == MessageKind::kViewRequest ||
                  stream.kind == MessageKind::kCommand || stream.kind == MessageKind::kMembership ||
                  stream.kind == MessageKind::kDetections)
        << stream.topic;
  }
}

TEST(TransportEnvelope, RoundTripsEveryFieldAndFiveMegabytes) {
  auto server = MakeParticipant(10);
  auto client = MakeParticipant(10);
  ASSERT_TRUE(server && client);
  auto writer = Unwrap(EnvelopeWriter::Create(*client, MessageKind::kDepthFrame));
  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kDepthFrame));
  ASSERT_TRUE(writer && reader);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));
  ASSERT_TRUE(reader->WaitForWriters(1, 5.0));
  EXPECT_EQ(writer->MatchedReaders(), 1);
  EXPECT_EQ(reader->MatchedWriters(), 1);

  Envelope sent;
  sent.session_id = "session-\xc3\xa9-7";
  sent.client_id = "glasses-a";
  sent.seq = 0xfedcba9876543210ull;
  sent.stamp_ns = -1234567890123456789;
  sent.kind = static_cast<int32_t>(MessageKind::kDepthFrame);
  sent.payload = RandomBytes(5 * 1024 * 1024, 42);
  ASSERT_TRUE(writer->Write(sent).ok());
  Envelope empty = MakeEnvelope("glasses-a", 2, MessageKind::kDepthFrame, "");
  empty.kind = -5;  // not a known kind: the transport carries it, the receiver judges it
  ASSERT_TRUE(writer->Write(empty).ok());

  std::vector<Envelope> got = TakeAtLeast(*reader, 2, 5.0);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].session_id, sent.session_id);
  EXPECT_EQ(got[0].client_id, sent.client_id);
  EXPECT_EQ(got[0].seq, sent.seq);
  EXPECT_EQ(got[0].stamp_ns, sent.stamp_ns);
  EXPECT_EQ(got[0].kind, sent.kind);
  ASSERT_EQ(got[0].payload.size(), sent.payload.size());
  EXPECT_TRUE(got[0].payload == sent.payload) << "5 MB payload differs after the trip";
  EXPECT_EQ(got[1].seq, 2u);
  EXPECT_EQ(got[1].kind, -5);
  EXPECT_TRUE(got[1].payload.empty());

  // Ids that DDS strings cannot carry are refused, not truncated.
  Envelope nul = MakeEnvelope(std::string("glasses\0a", 9), 3, MessageKind::kDepthFrame, "x");
  EXPECT_EQ(writer->Write(nul).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(reader->Take().empty());
}

TEST(TransportEnvelope, CommandsKeepAllPreservesOrder) {
  auto server = MakeParticipant(11);
  auto client = MakeParticipant(11);
  ASSERT_TRUE(server && client);
  auto writer = Unwrap(EnvelopeWriter::Create(*client, MessageKind::kCommand));
  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kCommand));
  ASSERT_TRUE(writer && reader);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));

  // Nothing is taken while writing: keep-all must hold every command.
  constexpr int kCommands = 300;
  for (int i = 0; i < kCommands; ++i) {
    proto::Status payload;
    payload.set_message("label tree #" + std::to_string(i));
    payload.set_seq(static_cast<uint64_t>(i));
    ASSERT_TRUE(writer
                    ->Write(MakeEnvelope("glasses-a", static_cast<uint64_t>(i),
                                         MessageKind::kCommand, payload.SerializeAsString()))
                    .ok());
  }
  ASSERT_TRUE(writer->Flush(5.0).ok());

  std::vector<Envelope> got = TakeAtLeast(*reader, kCommands, 5.0);
  ASSERT_EQ(got.size(), static_cast<size_t>(kCommands));
  for (int i = 0; i < kCommands; ++i) {
    EXPECT_EQ(got[i].seq, static_cast<uint64_t>(i));
    proto::Status payload;
    ASSERT_TRUE(payload.ParseFromString(got[i].payload));
    EXPECT_EQ(payload.message(), "label tree #" + std::to_string(i));
  }
  EXPECT_TRUE(
      reader->Take()
          .empty());  // Nothing was lost or rejected on the way (the counts the server publishes).
  EXPECT_EQ(reader->SamplesLost(), 0u);
  EXPECT_EQ(reader->SamplesRejected(), 0u);
}

TEST(TransportEnvelope, ViewsKeepOnlyTheLatestPerClient) {
  auto server = MakeParticipant(12);
  auto client = MakeParticipant(12);
  ASSERT_TRUE(server && client);
  auto writer = Unwrap(EnvelopeWriter::Create(*server, MessageKind::kRaycastView));
  auto reader = Unwrap(EnvelopeReader::Create(*client, MessageKind::kRaycastView));
  ASSERT_TRUE(writer && reader);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));

  for (uint64_t seq = 1; seq <= 3; ++seq) {
    ASSERT_TRUE(writer
                    ->Write(MakeEnvelope("glasses-a", seq, MessageKind::kRaycastView,
                                         "view a" + std::to_string(seq)))
                    .ok());
  }
  for (uint64_t seq = 11; seq <= 12; ++seq) {
    ASSERT_TRUE(writer
                    ->Write(MakeEnvelope("glasses-b", seq, MessageKind::kRaycastView,
                                         "view b" + std::to_string(seq)))
                    .ok());
  }
  ASSERT_TRUE(writer->Flush(5.0).ok());

  std::vector<Envelope> got = reader->Take();
  ASSERT_EQ(got.size(), 2u);  // one per instance (session, client)
  std::sort(got.begin(), got.end(),
            [](const Envelope& a, const Envelope& b) { return a.client_id < b.client_id; });
  EXPECT_EQ(got[0].client_id, "glasses-a");
  EXPECT_EQ(got[0].seq, 3u);
  EXPECT_EQ(got[0].payload, "view a3");
  EXPECT_EQ(got[1].client_id, "glasses-b");
  EXPECT_EQ(got[1].seq, 12u);
  EXPECT_EQ(got[1].payload, "view b12");
}

TEST(TransportEnvelope, ClientFilterDropsOtherClients) {
  auto server = MakeParticipant(13);
  auto client = MakeParticipant(13);
  ASSERT_TRUE(server && client);
  auto writer = Unwrap(EnvelopeWriter::Create(*server, MessageKind::kStatus));
  auto mine =
      Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus, kDefaultPartition, "glasses-b"));
  auto all = Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus));
  ASSERT_TRUE(writer && mine && all);
  ASSERT_TRUE(writer->WaitForReaders(2, 5.0));

  const char* const kClients[] = {"glasses-a", "glasses-b", "glasses-c"};
  uint64_t seq = 0;
  for (int round = 0; round < 4; ++round) {
    for (const char* client_id : kClients) {
      ASSERT_TRUE(
          writer->Write(MakeEnvelope(client_id, ++seq, MessageKind::kStatus, client_id)).ok());
    }
  }
  ASSERT_TRUE(writer->Flush(5.0).ok());

  std::vector<Envelope> got = mine->Take();
  ASSERT_EQ(got.size(), 4u);
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].client_id, "glasses-b");
    EXPECT_EQ(got[i].payload, "glasses-b");
    EXPECT_EQ(got[i].seq, 2 + 3 * i);
  }
  EXPECT_EQ(mine->DiscardedByFilter(), 8u);
  EXPECT_EQ(all->Take().size(), 12u);  // the unfiltered reader saw everything
  EXPECT_EQ(all->DiscardedByFilter(), 0u);
}

// Take's keep function sees each envelope's ids, seq, kind and writer before its payload is
// copied; what it refuses is dropped, the rest come whole.
TEST(TransportEnvelope, KeepFunctionDropsEnvelopesBeforeTheirPayload) {
  auto server = MakeParticipant(23);
  auto client = MakeParticipant(23);
  ASSERT_TRUE(server && client);
  auto writer = Unwrap(EnvelopeWriter::Create(*client, MessageKind::kDepthFrame));
  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kDepthFrame));
  ASSERT_TRUE(writer && reader);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));
  const char* const kClients[] = {"glasses-a", "flood-1", "glasses-b", "flood-2"};
  uint64_t seq = 0;
  for (const char* client_id : kClients) {
    ++seq;
    ASSERT_TRUE(writer
                    ->Write(MakeEnvelope(client_id, seq, MessageKind::kDepthFrame,
                                         RandomBytes(70000, static_cast<uint32_t>(seq))))
                    .ok());
  }
  ASSERT_TRUE(writer->Flush(5.0).ok());
  ASSERT_TRUE(reader->WaitForData(5.0));

  int asked = 0;
  std::vector<Envelope> got;
  const auto start = std::chrono::steady_clock::now();
  while (got.size() < 2 && SecondsSince(start) < 5.0) {
    for (Envelope& e : reader->Take(16, nullptr, [&](const Envelope& ids) {
           ++asked;
           EXPECT_TRUE(ids.payload.empty()) << "asked before the payload is copied";
           EXPECT_FALSE(ids.writer.empty());
           EXPECT_EQ(ids.kind, static_cast<int32_t>(MessageKind::kDepthFrame));
           return ids.client_id.rfind("flood", 0) != 0;
         })) {
      got.push_back(std::move(e));
    }
  }
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(asked, 4);
  for (const Envelope& e : got) {
    EXPECT_EQ(e.client_id.rfind("glasses", 0), 0u);
    EXPECT_EQ(e.payload, RandomBytes(70000, static_cast<uint32_t>(e.seq)));
  }
  EXPECT_TRUE(reader->Take().empty()) << "the dropped envelopes are gone from the cache";
}

TEST(TransportWait, WaitForDataTimesOutAndWakesOnData) {
  auto server = MakeParticipant(14);
  auto client = MakeParticipant(14);
  ASSERT_TRUE(server && client);
  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kViewRequest));
  ASSERT_TRUE(reader);

  auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(reader->WaitForData(0.3));
  EXPECT_GE(SecondsSince(start), 0.29);
  EXPECT_FALSE(reader->WaitForWriters(1, 0.2));
  EXPECT_EQ(reader->MatchedWriters(), 0);
  EXPECT_TRUE(reader->Take().empty());

  auto writer = Unwrap(EnvelopeWriter::Create(*client, MessageKind::kViewRequest));
  ASSERT_TRUE(writer);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));
  std::thread sender([&writer] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    EXPECT_TRUE(
        writer->Write(MakeEnvelope("glasses-a", 1, MessageKind::kViewRequest, "pose")).ok());
  });
  start = std::chrono::steady_clock::now();
  const bool woke = reader->WaitForData(20.0);
  const double waited_s = SecondsSince(start);
  sender.join();
  EXPECT_TRUE(woke);
  EXPECT_LT(waited_s, 10.0);  // woke for the data, long before the timeout
  std::vector<Envelope> got = reader->Take();
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].payload, "pose");
}

TEST(TransportPartition, TilesAreSeparatedByPartition) {
  auto server = MakeParticipant(17);
  auto client = MakeParticipant(17);
  ASSERT_TRUE(server && client);
  auto tile1_writer = Unwrap(EnvelopeWriter::Create(*client, MessageKind::kDepthFrame, "tile-1"));
  auto tile0_reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kDepthFrame, "tile-0"));
  auto any_tile_reader =
      Unwrap(EnvelopeReader::Create(*server, MessageKind::kDepthFrame, "tile-*"));
  ASSERT_TRUE(tile1_writer && tile0_reader && any_tile_reader);
  ASSERT_TRUE(any_tile_reader->WaitForWriters(1, 5.0));
  ASSERT_TRUE(
      tile1_writer->Write(MakeEnvelope("glasses-a", 1, MessageKind::kDepthFrame, "f")).ok());
  ASSERT_TRUE(tile1_writer->Flush(5.0).ok());
  EXPECT_EQ(tile1_writer->MatchedReaders(), 1);
  EXPECT_EQ(tile0_reader->MatchedWriters(), 0);
  EXPECT_TRUE(tile0_reader->Take().empty());
  std::vector<Envelope> got = any_tile_reader->Take();
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].payload, "f");
}

// A client id becomes one partition name: never a pattern, never a path into another client's.
TEST(TransportPartition, ClientPartitionEscapesPatternsAndSeparators) {
  EXPECT_EQ(ClientPartition("tile-0", "glasses-a_1.2"), "tile-0/client/glasses-a_1.2");
  EXPECT_EQ(ClientPartition("tile-0", "*"), "tile-0/client/%2A");
  EXPECT_EQ(ClientPartition("tile-0", "a?b[c]\\d"), "tile-0/client/a%3Fb%5Bc%5D%5Cd");
  EXPECT_EQ(ClientPartition("tile-0", "x/client/y"), "tile-0/client/x%2Fclient%2Fy");
  EXPECT_EQ(ClientPartition("tile-0", "50%"), "tile-0/client/50%25");
  EXPECT_EQ(ClientPartition("tile-0", std::string("\x01\xff", 2)), "tile-0/client/%01%FF");
  EXPECT_NE(ClientPartition("tile-0", "a%2A"), ClientPartition("tile-0", "a*"));
  EXPECT_EQ(EveryClientPartition("tile-0"), "tile-0/client/*");
}

// What the server's writer of a client's partition writes before the client's reader matched
// reaches it once it matches (the one-client streams are transient-local): here the reader comes
// after the writes. A client's partition reaches no other client's reader and none in the tile's
// partition; the pattern of every client's matches them all.
TEST(TransportPartition, ClientWritersReachOnlyTheirClientAlsoWhenMatchedLate) {
  auto server = MakeParticipant(213);
  auto client = MakeParticipant(213);
  ASSERT_TRUE(server && client);
  auto to_a = Unwrap(EnvelopeWriter::Create(*server, MessageKind::kStatus,
                                            ClientPartition(kDefaultPartition, "glasses-a")));
  ASSERT_TRUE(to_a);
  for (uint64_t seq = 1; seq <= 3; ++seq) {
    ASSERT_TRUE(to_a->Write(MakeEnvelope("glasses-a", seq, MessageKind::kStatus, "a")).ok());
  }
  auto a = Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus,
                                         ClientPartition(kDefaultPartition, "glasses-a")));
  auto b = Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus,
                                         ClientPartition(kDefaultPartition, "glasses-b")));
  auto tile = Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus, kDefaultPartition));
  auto every = Unwrap(EnvelopeReader::Create(*client, MessageKind::kStatus,
                                             EveryClientPartition(kDefaultPartition)));
  ASSERT_TRUE(a && b && tile && every);
  const std::vector<Envelope> got = TakeAtLeast(*a, 3, 5.0);
  ASSERT_EQ(got.size(), 3u);
  for (size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i].seq, i + 1);
  EXPECT_EQ(TakeAtLeast(*every, 3, 5.0).size(), 3u);
  EXPECT_EQ(to_a->MatchedReaders(), 2);  // a's and the pattern's
  EXPECT_TRUE(b->Take().empty());
  EXPECT_TRUE(tile->Take().empty());
  EXPECT_EQ(b->MatchedWriters(), 0);
  EXPECT_EQ(tile->MatchedWriters(), 0);
}

TEST(TransportParticipant, BadConfigGivesStatus) {
  auto missing = Participant::Create(20, "/nonexistent/cyclonedds.xml");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/cyclonedds.xml"), std::string::npos);

  auto directory = Participant::Create(20, "/tmp");
  EXPECT_EQ(directory.status().code(), StatusCode::kNotFound);

  // Cyclone 0.10 rejects unknown elements; that must come back as a status, not an abort.
  const std::string bad_path = ::testing::TempDir() + "/transport_test_bad_config.xml";
  std::ofstream(bad_path) << "<CycloneDDS><Domain Id=\"any\"><General><NoSuchSetting>1"
                             "</NoSuchSetting></General></Domain></CycloneDDS>\n";
  auto bad = Participant::Create(20, bad_path);
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument) << bad.status().ToString();
  std::filesystem::remove(bad_path);

  EXPECT_EQ(Participant::Create(-1, kLoopbackConfig).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Participant::Create(233, kLoopbackConfig).status().code(),
            StatusCode::kInvalidArgument);

  // After the failures the domain id is still usable.
  EXPECT_TRUE(MakeParticipant(20) != nullptr);
}

TEST(TransportParticipant, SharesOneDomainPerProcess) {
  auto first = MakeParticipant(18);
  auto second = MakeParticipant(18);
  ASSERT_TRUE(first && second);
  // Another config for a domain this process already runs is refused, not silently ignored.
  const std::string other_path = ::testing::TempDir() + "/transport_test_other_config.xml";
  std::filesystem::copy_file(kLoopbackConfig, other_path,
                             std::filesystem::copy_options::overwrite_existing);
  EXPECT_EQ(Participant::Create(18, other_path).status().code(), StatusCode::kInvalidArgument);
  std::filesystem::remove(other_path);

  // Deleting one participant leaves the other (and the shared domain) working.
  first.reset();
  auto writer = Unwrap(EnvelopeWriter::Create(*second, MessageKind::kStatus));
  auto reader = Unwrap(EnvelopeReader::Create(*second, MessageKind::kStatus));
  ASSERT_TRUE(writer && reader);
  ASSERT_TRUE(writer->WaitForReaders(1, 5.0));
  ASSERT_TRUE(writer->Write(MakeEnvelope("glasses-a", 1, MessageKind::kStatus, "ok")).ok());
  ASSERT_TRUE(writer->Flush(5.0).ok());
  EXPECT_EQ(reader->Take().size(), 1u);
}

TEST(TransportParticipant, EndpointsOutlivingTheirParticipantFailCleanly) {
  auto participant = MakeParticipant(21);
  ASSERT_TRUE(participant);
  auto writer = Unwrap(EnvelopeWriter::Create(*participant, MessageKind::kCommand));
  auto reader = Unwrap(EnvelopeReader::Create(*participant, MessageKind::kCommand));
  ASSERT_TRUE(writer && reader);
  participant.reset();  // deletes the DDS writer and reader with it
  const Status written = writer->Write(MakeEnvelope("glasses-a", 1, MessageKind::kCommand, "c"));
  EXPECT_EQ(written.code(), StatusCode::kUnavailable) << written.ToString();
  EXPECT_EQ(writer->MatchedReaders(), 0);
  EXPECT_FALSE(writer->WaitForReaders(1, 0.05));
  EXPECT_TRUE(reader->Take().empty());
  EXPECT_FALSE(reader->WaitForData(0.05));
  EXPECT_EQ(reader->AliveWriters(), 0);
  // The domain is gone with its last participant: the id can be opened again.
  EXPECT_TRUE(MakeParticipant(21) != nullptr);
}

TEST(TransportParticipant, DefaultConfigFollowsEnvironment) {
  const char* saved = std::getenv("CYCLONEDDS_URI");
  const std::string saved_value = saved != nullptr ? saved : "";
  unsetenv("CYCLONEDDS_URI");
  {
    auto participant = Unwrap(Participant::Create(19));
    ASSERT_TRUE(participant);
    EXPECT_EQ(
        participant->config_origin(),
        std::filesystem::absolute(ProjectRoot() + "/deploy/cyclonedds-loopback.xml").string());
  }
  setenv("CYCLONEDDS_URI", ("file://" + kLoopbackConfig).c_str(), 1);
  {
    auto participant = Unwrap(Participant::Create(19));
    ASSERT_TRUE(participant);
    EXPECT_EQ(participant->config_origin(), "$CYCLONEDDS_URI");
  }
  if (saved != nullptr) {
    setenv("CYCLONEDDS_URI", saved_value.c_str(), 1);
  } else {
    unsetenv("CYCLONEDDS_URI");
  }
}

// The writing side of TransportProcesses.FramesAndCommandsCrossProcess, in a forked child: a
// client sending a 5 MB and a 30 MB frame and a run of commands. Returns the exit code.
int RunClientProcess(int domain_id, const std::string& frame_a, const std::string& frame_b,
                     int commands) {
  auto participant = Participant::Create(domain_id, kLoopbackConfig);
  if (!participant.ok()) return 10;
  auto frames = EnvelopeWriter::Create(**participant, MessageKind::kDepthFrame);
  auto command_writer = EnvelopeWriter::Create(**participant, MessageKind::kCommand);
  if (!frames.ok() || !command_writer.ok()) return 11;
  if (!(*frames)->WaitForReaders(1, 10.0) || !(*command_writer)->WaitForReaders(1, 10.0)) {
    return 12;
  }
  if (!(*frames)->Write(MakeEnvelope("glasses-a", 1, MessageKind::kDepthFrame, frame_a)).ok()) {
    return 13;
  }
  if (!(*frames)->Write(MakeEnvelope("glasses-a", 2, MessageKind::kDepthFrame, frame_b)).ok()) {
    return 14;
  }
  for (int i = 0; i < commands; ++i) {
    const Envelope command = MakeEnvelope("glasses-a", static_cast<uint64_t>(100 + i),
                                          MessageKind::kCommand, "command " + std::to_string(i));
    if (!(*command_writer)->Write(command).ok()) return 15;
  }
  if (!(*frames)->Flush(10.0).ok() || !(*command_writer)->Flush(10.0).ok()) return 16;
  return 0;
}

TEST(TransportProcesses, FramesAndCommandsCrossProcess) {
  // Cyclone's threads do not survive fork(): fork before this process starts any.
  ASSERT_EQ(ThreadCount(), 1) << "run this test in its own process (ctest does)";
  constexpr int kDomain = 15;
  constexpr int kCommands = 50;
  const std::string frame_a = RandomBytes(5 * 1024 * 1024, 1);
  const std::string frame_b = RandomBytes(30 * 1024 * 1024, 2);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) _exit(RunClientProcess(kDomain, frame_a, frame_b, kCommands));
  ChildProcess child(pid);

  auto server = MakeParticipant(kDomain);
  ASSERT_TRUE(server);
  auto frames = Unwrap(EnvelopeReader::Create(*server, MessageKind::kDepthFrame));
  auto commands = Unwrap(EnvelopeReader::Create(*server, MessageKind::kCommand));
  ASSERT_TRUE(frames && commands);
  ASSERT_TRUE(frames->WaitForWriters(1, 10.0));

  std::vector<Envelope> got_frames = TakeAtLeast(*frames, 2, 10.0);
  std::vector<Envelope> got_commands = TakeAtLeast(*commands, kCommands, 10.0);
  EXPECT_EQ(child.Wait(10.0), 0);

  ASSERT_EQ(got_frames.size(), 2u);
  EXPECT_EQ(got_frames[0].seq, 1u);
  EXPECT_TRUE(got_frames[0].payload == frame_a) << "5 MB frame differs";
  EXPECT_EQ(got_frames[1].seq, 2u);
  EXPECT_EQ(got_frames[1].payload.size(), frame_b.size());
  EXPECT_TRUE(got_frames[1].payload == frame_b) << "30 MB frame differs";
  ASSERT_EQ(got_commands.size(), static_cast<size_t>(kCommands));
  for (int i = 0; i < kCommands; ++i) {
    EXPECT_EQ(got_commands[i].seq, static_cast<uint64_t>(100 + i));
    EXPECT_EQ(got_commands[i].payload, "command " + std::to_string(i));
  }
}

// A server process that publishes one ServerStats, says so on `ready_fd`, and runs until killed.
[[noreturn]] void RunStatsServerProcess(int domain_id, int ready_fd) {
  auto participant = Participant::Create(domain_id, kLoopbackConfig);
  if (!participant.ok()) _exit(10);
  auto writer = EnvelopeWriter::Create(**participant, MessageKind::kServerStats);
  if (!writer.ok()) _exit(11);
  proto::ServerStats stats;
  stats.set_frames_fused(1234);
  stats.set_uptime_ms(99);
  if (!(*writer)
           ->Write(MakeEnvelope("server", 7, MessageKind::kServerStats, stats.SerializeAsString()))
           .ok()) {
    _exit(12);
  }
  const char ready = 'r';
  if (write(ready_fd, &ready, 1) != 1) _exit(13);
  while (true) pause();
}

TEST(TransportProcesses, ServerStatsReachLateReadersAndLivelinessEndsWithTheServer) {
  ASSERT_EQ(ThreadCount(), 1) << "run this test in its own process (ctest does)";
  constexpr int kDomain = 16;
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(ready[0]);
    RunStatsServerProcess(kDomain, ready[1]);
  }
  ChildProcess child(pid);
  close(ready[1]);
  pollfd poll_ready{ready[0], POLLIN, 0};
  ASSERT_EQ(poll(&poll_ready, 1, 10'000), 1) << "the server process did not publish";
  close(ready[0]);

  // The stats were written before this reader existed: transient-local delivers them anyway.
  auto client = MakeParticipant(kDomain);
  ASSERT_TRUE(client);
  auto reader = Unwrap(EnvelopeReader::Create(*client, MessageKind::kServerStats));
  ASSERT_TRUE(reader);
  ASSERT_TRUE(reader->WaitForWriters(1, 10.0));
  std::vector<Envelope> got = TakeAtLeast(*reader, 1, 10.0);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].seq, 7u);
  proto::ServerStats stats;
  ASSERT_TRUE(stats.ParseFromString(got[0].payload));
  EXPECT_EQ(stats.frames_fused(), 1234u);
  const auto alive_start = std::chrono::steady_clock::now();
  while (reader->AliveWriters() < 1 && SecondsSince(alive_start) < 5.0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(reader->AliveWriters(), 1);

  // A crash sends no goodbye: only the lease tells the client that the server is gone.
  child.Kill();
  const auto killed = std::chrono::steady_clock::now();
  while (reader->AliveWriters() > 0 && SecondsSince(killed) < kServerStatsLeaseS + 5.0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const double gone_after_s = SecondsSince(killed);
  EXPECT_EQ(reader->AliveWriters(), 0);
  RecordProperty("liveliness_lost_after_ms", static_cast<int>(gone_after_s * 1000));
  std::printf("liveliness lost %.2f s after the kill\n", gone_after_s);
}

// A member process that joins (one membership envelope once the reader matched), says so on
// `ready_fd`, and runs until killed.
[[noreturn]] void RunMemberProcess(int domain_id, int ready_fd) {
  auto participant = Participant::Create(domain_id, kLoopbackConfig);
  if (!participant.ok()) _exit(10);
  auto writer = EnvelopeWriter::Create(**participant, MessageKind::kMembership);
  if (!writer.ok()) _exit(11);
  if (!(*writer)->WaitForReaders(1, 10.0)) _exit(12);
  if (!(*writer)->Write(MakeEnvelope("member-1", 1, MessageKind::kMembership, "join")).ok()) {
    _exit(13);
  }
  const char ready = 'r';
  if (write(ready_fd, &ready, 1) != 1) _exit(14);
  while (true) pause();
}

// A killed writer process says nothing: the membership stream's lease ends its instance, and Take
// names the instance (its ids) once, while the other instances' envelopes come as before.
TEST(TransportProcesses, EndedInstancesNameAKilledWriter) {
  ASSERT_EQ(ThreadCount(), 1) << "run this test in its own process (ctest does)";
  constexpr int kDomain = 17;
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(ready[0]);
    RunMemberProcess(kDomain, ready[1]);
  }
  ChildProcess child(pid);
  close(ready[1]);
  auto server = MakeParticipant(kDomain);
  ASSERT_TRUE(server);
  auto reader = Unwrap(EnvelopeReader::Create(*server, MessageKind::kMembership));
  ASSERT_TRUE(reader);
  pollfd poll_ready{ready[0], POLLIN, 0};
  ASSERT_EQ(poll(&poll_ready, 1, 15'000), 1) << "the member process did not join";
  close(ready[0]);
  std::vector<Envelope> ended;
  std::vector<Envelope> got;
  const auto start = std::chrono::steady_clock::now();
  while (got.empty() && SecondsSince(start) < 5.0) {
    reader->WaitForData(0.1);
    got = reader->Take(16, &ended);
  }
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].client_id, "member-1");
  EXPECT_EQ(got[0].payload, "join");
  EXPECT_TRUE(ended.empty());

  child.Kill();
  const auto killed = std::chrono::steady_clock::now();
  while (ended.empty() && SecondsSince(killed) < kMembershipLeaseS + 5.0) {
    reader->WaitForData(0.05);
    for (Envelope& e : reader->Take(16, &ended)) got.push_back(std::move(e));
  }
  const double ended_after_s = SecondsSince(killed);
  ASSERT_EQ(ended.size(), 1u);
  EXPECT_EQ(ended[0].client_id, "member-1");
  EXPECT_EQ(ended[0].session_id, "session-1");
  EXPECT_TRUE(ended[0].payload.empty());
  EXPECT_EQ(got.size(), 1u);  // no envelope for the ended instance
  RecordProperty("instance_ended_after_ms", static_cast<int>(ended_after_s * 1000));
  std::printf("instance ended %.2f s after the kill\n", ended_after_s);
}

}  // namespace
}  // namespace paintbrush::transport
