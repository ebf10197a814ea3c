// The DDS transport: envelopes (ids, sequence number, stamp, kind, protobuf payload) carried over
// Cyclone DDS, one topic per stream, with QoS chosen for what each stream carries. Plain C++ over
// the Cyclone C API; no DDS type appears here, so only dds_transport.cc includes dds/dds.h. The
// streams and their QoS are the table in common/transport/streams.h.
//
// Thread safety, once and precisely: Cyclone's C API may be called from any thread on any entity
// concurrently, and the classes below keep no mutable state of their own besides an atomic
// counter, so every method of every class is thread safe. Destruction is not: destroy an object
// only when no other thread uses it. Destroy writers and readers before their Participant; if the
// participant goes first (it deletes its DDS children), their calls fail cleanly (UNAVAILABLE,
// false, empty) instead of crashing.
#pragma once

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "common/status.h"
#include "common/transport/streams.h"

namespace paintbrush::transport {

// One message on the wire. Value type. The instance key is (session_id, client_id): keep-last
// histories are per client of a session. Ids may not contain NUL bytes (DDS strings are C strings).
struct Envelope {
  std::string session_id, client_id;
  uint64_t seq = 0;      // per writer and stream, increasing
  int64_t stamp_ns = 0;  // sender's clock when the payload was made
  int32_t kind = 0;      // a MessageKind, unchecked (the receiver validates)
  std::string payload;   // serialized protobuf message, bytes
  // Set by Take, ignored by Write: the DDS participant whose writer sent the envelope, as its GUID
  // in 32 hex digits (WriterId). Unlike the ids above it cannot be chosen by the sender: Cyclone
  // learns it in discovery (with DDS Security, from the authenticated identity). Empty when it
  // could not be looked up (the writer was already gone) and for envelopes made in-process.
  std::string writer = {};  // initialised here: brace inits that stop before it stay valid
};

// DDS partition of the one map tile served today; tiles of a larger map will be "tile-<id>".
inline constexpr char kDefaultPartition[] = "tile-0";

// The partition of one client's Audience::kOneClient streams (its views and statuses) in the
// tile partition `tile`: "<tile>/client/<client_id>". Every byte of the id outside
// [A-Za-z0-9_.-] is written as %XX (hex), so that an id can neither be a DDS partition pattern
// ("*", "?", "[") nor reach into another client's partition ("/"). With DDS Security a device's
// permissions name this partition of its own id (deploy/security/make_security.sh).
std::string ClientPartition(const std::string& tile, const std::string& client_id);
// A pattern matching the client partitions of every client in `tile`: "<tile>/client/*".
std::string EveryClientPartition(const std::string& tile);

// A DDS domain participant with the Paintbrush topics created on it. Thread safe (immutable after
// creation). Several participants on one domain id in one process share one Cyclone domain (and
// its config), which is created with the first and deleted with the last.
class Participant {
 public:
  // `domain_id` in 0..232. `config_path`: a Cyclone DDS XML file; empty means $CYCLONEDDS_URI if
  // set (passed to Cyclone as is), else ProjectRoot() + "/deploy/cyclonedds-loopback.xml".
  // NOT_FOUND when the file cannot be read, INVALID_ARGUMENT for a bad domain id, a config Cyclone
  // rejects (its reasons go to stderr), or a config other than the one this process already uses
  // for that domain.
  static Result<std::unique_ptr<Participant>> Create(int domain_id,
                                                     const std::string& config_path = "");
  ~Participant();
  Participant(const Participant&) = delete;
  Participant& operator=(const Participant&) = delete;

  int domain_id() const { return domain_id_; }
  // This participant's GUID in 32 hex digits: what Envelope::writer says of its writers' envelopes.
  std::string Guid() const;
  // Where the config came from ("/.../deploy/cyclonedds-loopback.xml" or "$CYCLONEDDS_URI").
  const std::string& config_origin() const { return config_origin_; }

 private:
  friend class EnvelopeWriter;
  friend class EnvelopeReader;
  friend class InstanceGate;
  Participant(int domain_id, std::string config_origin)
      : domain_id_(domain_id), config_origin_(std::move(config_origin)) {}
  int32_t TopicOf(MessageKind kind) const;

  const int domain_id_;
  const std::string config_origin_;
  bool shares_domain_ = false;  // holds a reference on the process-wide domain of domain_id_
  int32_t participant_ = 0;     // dds_entity_t
  std::array<int32_t, kStreamCount> topics_ =
      {};  // dds_entity_t per stream, children of participant_
};

// Writes envelopes of one kind (its stream) in one partition. Thread safe (concurrent Writes are
// serialized by Cyclone; each is delivered whole).
class EnvelopeWriter {
 public:
  // Destroy the writer before `participant`. PERMISSION_DENIED when DDS Security's permissions
  // do not let the participant publish the stream's topic.
  static Result<std::unique_ptr<EnvelopeWriter>> Create(
      const Participant& participant, MessageKind kind,
      const std::string& partition = kDefaultPartition);
  ~EnvelopeWriter();
  EnvelopeWriter(const EnvelopeWriter&) = delete;
  EnvelopeWriter& operator=(const EnvelopeWriter&) = delete;

  // Serializes and sends `envelope` (the payload is not copied before serialization). Blocks while
  // reliable readers have not acknowledged enough earlier data, up to the stream's
  // max_blocking_s, then gives TIMEOUT. INVALID_ARGUMENT for ids with NUL bytes or a
  // payload of 4 GiB or more. Writing with no reader matched succeeds and reaches nobody.
  Status Write(const Envelope& envelope);
  // Waits until at least `count` readers match (publication matched); false on timeout.
  bool WaitForReaders(int count, double timeout_s);
  int MatchedReaders() const;
  // Waits until every matched reader has acknowledged everything written so far: it has reached
  // the readers' processes and enters their caches moments later at most. TIMEOUT otherwise. Use
  // before exiting so that commands are not lost with the process.
  Status Flush(double timeout_s);
  MessageKind kind() const { return kind_; }

 private:
  EnvelopeWriter(MessageKind kind, int32_t publisher, int32_t writer)
      : kind_(kind), publisher_(publisher), writer_(writer) {}

  const MessageKind kind_;
  const int32_t publisher_;  // dds_entity_t, owns writer_
  const int32_t writer_;     // dds_entity_t
};

// Takes envelopes from one kind's stream in one partition (DDS partition names; wildcards such as
// "tile-*" match several). Thread safe; concurrent Takes split the samples between them.
class EnvelopeReader {
 public:
  // Destroy the reader before `participant`. A non-empty `only_client_id` keeps only envelopes of
  // that client: the others are taken from DDS and discarded (counted in DiscardedByFilter()).
  // PERMISSION_DENIED when DDS Security's permissions do not let the participant subscribe.
  static Result<std::unique_ptr<EnvelopeReader>> Create(
      const Participant& participant, MessageKind kind,
      const std::string& partition = kDefaultPartition, const std::string& only_client_id = "");
  ~EnvelopeReader();
  EnvelopeReader(const EnvelopeReader&) = delete;
  EnvelopeReader& operator=(const EnvelopeReader&) = delete;

  // Removes up to `max` envelopes from the reader's cache and returns them. Within one
  // (session_id, client_id) they come in the order written; across instances in no set order.
  // Empty when nothing is there; never blocks.
  std::vector<Envelope> Take(size_t max = 64) { return Take(max, nullptr); }
  // As Take, and appends to `ended` one envelope (ids only, kind 0, no payload) for every
  // (session_id, client_id) whose writers are all gone: deleted, or their liveliness lease ran
  // out (a crashed process). `ended` may be null. With `keep`, an envelope for which keep(its
  // ids, seq, kind and writer; no payload yet) is false is dropped before its payload is
  // copied: a flood the receiver refuses by its ids costs it no copy.
  using KeepFn = std::function<bool(const Envelope& without_payload)>;
  std::vector<Envelope> Take(size_t max, std::vector<Envelope>* ended, const KeepFn& keep = {});
  // Blocks until the reader's cache holds something or `timeout_s` passes (false then). Wakes for
  // anything Take removes, so with a client filter, or when a writer goes away (an instance state
  // change carries no envelope), the next Take can be empty: take, then wait again.
  bool WaitForData(double timeout_s);
  // Waits until at least `count` writers match (subscription matched); false on timeout.
  bool WaitForWriters(int count, double timeout_s);
  int MatchedWriters() const;
  // Matched writers whose liveliness lease has not run out. For streams without a lease (all but
  // kServerStats today) this equals the writers that are discovered and not deleted.
  int AliveWriters() const;
  // As AliveWriters, counting only the writers of participant `writer` (an Envelope::writer): a
  // writer of another participant on the same topic cannot keep a vanished one looking alive.
  int AliveWritersOf(const std::string& writer) const;
  // Samples DDS lost (never delivered) and rejected (over the reader's resource limits) on this
  // reader so far, from its sample-lost and sample-rejected statuses.
  uint64_t SamplesLost() const;
  uint64_t SamplesRejected() const;
  // Envelopes of other clients dropped by the `only_client_id` filter so far.
  uint64_t DiscardedByFilter() const { return discarded_.load(std::memory_order_relaxed); }
  MessageKind kind() const { return kind_; }

 private:
  struct Writers;  // the writers' participants and liveliness, by publication handle
  EnvelopeReader(MessageKind kind, int32_t subscriber, int32_t reader, int32_t read_condition,
                 std::string only_client_id, std::unique_ptr<Writers> writers);
  // The participant of the writer with this publication handle ("" when unknown).
  std::string WriterOf(uint64_t publication_handle) const;

  const MessageKind kind_;
  const int32_t subscriber_;      // dds_entity_t, owns reader_
  const int32_t reader_;          // dds_entity_t, owns read_condition_
  const int32_t read_condition_;  // dds_entity_t: any sample in the reader's cache
  const std::string only_client_id_;
  std::atomic<uint64_t> discarded_{0};
  // Filled by Take and by a liveliness listener on Cyclone's thread; outlives reader_.
  const std::unique_ptr<Writers> writers_;
};

}  // namespace paintbrush::transport
