#include "common/transport/dds_transport.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <type_traits>

#include <dds/dds.h>

#include "common/options.h"
#include "envelope.h"  // idlc output for common/transport/envelope.idl

namespace paintbrush::transport {
namespace {

static_assert(std::is_same_v<dds_entity_t, int32_t>, "the header stores handles as int32_t");

constexpr int kMaxDomainId = 232;  // port numbers of higher domain ids overflow 16 bits

// Owns a dds_qos_t.
struct QosDeleter {
  void operator()(dds_qos_t* qos) const { dds_delete_qos(qos); }
};
using QosPtr = std::unique_ptr<dds_qos_t, QosDeleter>;

dds_duration_t ToDuration(double seconds) {
  if (!(seconds > 0)) return 0;            // also NaN
  if (seconds > 1e9) return DDS_INFINITY;  // "forever", kNoLease among them
  return static_cast<dds_duration_t>(seconds * 1e9);
}

// The QoS of a kind's stream (its row of kStreams), applied alike to its topic, writers and
// readers so that they always match.
QosPtr MakeQos(MessageKind kind) {
  const StreamSpec& spec = StreamOf(kind);
  QosPtr qos(dds_create_qos());
  dds_qset_reliability(qos.get(),
                       spec.reliability == Reliability::kReliable ? DDS_RELIABILITY_RELIABLE
                                                                  : DDS_RELIABILITY_BEST_EFFORT,
                       ToDuration(spec.max_blocking_s));
  dds_qset_durability(qos.get(), spec.durability == Durability::kTransientLocal
                                     ? DDS_DURABILITY_TRANSIENT_LOCAL
                                     : DDS_DURABILITY_VOLATILE);
  if (spec.keep_last == kKeepAll) {
    // Resource limits stay unlimited: a reader that rejected a command would lose it. Memory is
    // bounded by the writer instead, which blocks once too much is unacknowledged.
    dds_qset_history(qos.get(), DDS_HISTORY_KEEP_ALL, 0);
  } else {
    dds_qset_history(qos.get(), DDS_HISTORY_KEEP_LAST, spec.keep_last);
  }
  dds_qset_liveliness(qos.get(), DDS_LIVELINESS_AUTOMATIC, ToDuration(spec.lease_s));
  if (spec.durability == Durability::kTransientLocal) {
    // What a late reader gets is the durability service's history (Cyclone's default: the last
    // sample per instance), not the writer's: make it the stream's depth.
    dds_qset_durability_service(qos.get(), 0, DDS_HISTORY_KEEP_LAST, spec.keep_last,
                                DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  }
  return qos;
}

QosPtr MakePartitionQos(const std::string& partition) {
  QosPtr qos(dds_create_qos());
  dds_qset_partition1(qos.get(), partition.c_str());
  return qos;
}

std::string DdsError(const char* call, dds_return_t rc) {
  return std::string(call) + ": " + dds_strretcode(rc);
}

bool HasNul(const std::string& s) { return s.find('\0') != std::string::npos; }

Status NotPermitted(MessageKind kind, const char* what) {
  return Status(StatusCode::kPermissionDenied, std::string("DDS Security permissions do not let ") +
                                                   "this participant " + what + " " +
                                                   TopicName(kind));
}

// A GUID as 32 hex digits (prefix then entity id, as Cyclone's tools print it).
std::string GuidText(const dds_guid_t& guid) {
  std::string text(2 * sizeof(guid.v), '0');
  for (size_t i = 0; i < sizeof(guid.v); ++i) {
    std::snprintf(&text[2 * i], 3, "%02x", guid.v[i]);
  }
  return text;
}

// Waits until `count_now()` >= `count`, waking on status changes of `entity` (whose status mask
// selects the changes that matter). Waits in short slices so that another thread reading the same
// status (which resets its trigger) delays this one by at most a slice.
template <typename CountNow>
bool WaitForCount(dds_entity_t entity, int count, double timeout_s, CountNow count_now) {
  using Clock = std::chrono::steady_clock;
  const auto deadline =
      Clock::now() + std::chrono::nanoseconds(ToDuration(std::min(timeout_s, 1e6)));
  const dds_entity_t waitset = dds_create_waitset(dds_get_participant(entity));
  if (waitset < 0) return count_now() >= count;
  dds_waitset_attach(waitset, entity, 0);
  bool reached = false;
  while (true) {
    if (count_now() >= count) {
      reached = true;
      break;
    }
    const auto remaining = deadline - Clock::now();
    if (remaining <= Clock::duration::zero()) break;
    const dds_duration_t slice = std::min<dds_duration_t>(
        DDS_MSECS(50), std::chrono::duration_cast<std::chrono::nanoseconds>(remaining).count());
    dds_waitset_wait(waitset, nullptr, 0, slice);
  }
  dds_delete(waitset);
  return reached;
}

// One Cyclone domain per domain id and process, shared by the Participants on it. Cyclone refuses
// to create a domain twice, and deleting a domain deletes every participant in it, so the first
// Participant creates it and the last one deletes it.
struct SharedDomain {
  dds_entity_t domain = 0;
  int users = 0;
  std::string config;  // what it was created from
};

std::mutex& DomainsMutex() {
  static std::mutex mutex;
  return mutex;
}
// Guarded by DomainsMutex(): the domains Participants hold, by domain id.
std::map<int, SharedDomain>& Domains() {
  static auto* domains = new std::map<int, SharedDomain>();  // never destroyed: used at exit
  return *domains;
}

Status AcquireDomain(int domain_id, const std::string& config, const std::string& origin) {
  const std::string name = "DDS domain " + std::to_string(domain_id);
  std::lock_guard<std::mutex> lock(DomainsMutex());
  auto it = Domains().find(domain_id);
  if (it != Domains().end()) {
    if (it->second.config != config) {
      return Status(StatusCode::kInvalidArgument, name + " is already open in this process with " +
                                                      it->second.config + ", not " + origin);
    }
    ++it->second.users;
    return Status::Ok();
  }
  const dds_entity_t domain =
      dds_create_domain(static_cast<dds_domainid_t>(domain_id), config.c_str());
  if (domain == DDS_RETCODE_PRECONDITION_NOT_MET) {
    return Status(StatusCode::kInvalidArgument,
                  name + " was created in this process outside paintbrush::transport");
  }
  if (domain < 0) {
    return Status(StatusCode::kInvalidArgument,
                  name + ": Cyclone DDS rejected the config from " + origin + " (" +
                      DdsError("dds_create_domain", domain) + "); it printed why on stderr");
  }
  Domains()[domain_id] = SharedDomain{domain, 1, config};
  return Status::Ok();
}

void ReleaseDomain(int domain_id) {
  std::lock_guard<std::mutex> lock(DomainsMutex());
  auto it = Domains().find(domain_id);
  if (it == Domains().end()) return;
  if (--it->second.users == 0) {
    dds_delete(it->second.domain);
    Domains().erase(it);
  }
}

// The config string for dds_create_domain and a name for it in messages.
Status ResolveConfig(const std::string& config_path, std::string* config, std::string* origin) {
  std::string path = config_path;
  if (path.empty()) {
    if (const char* uri = std::getenv("CYCLONEDDS_URI"); uri != nullptr && *uri != '\0') {
      *config = uri;
      *origin = "$CYCLONEDDS_URI";
      return Status::Ok();
    }
    path = ProjectRoot() + "/deploy/cyclonedds-loopback.xml";
  }
  std::error_code error;
  const std::filesystem::path absolute = std::filesystem::absolute(path, error);
  if (error || !std::ifstream(absolute).good() || std::filesystem::is_directory(absolute, error)) {
    return Status(StatusCode::kNotFound, "cannot read Cyclone DDS config file '" + path + "'");
  }
  // Cyclone reads a comma-separated list of URIs and XML fragments.
  if (absolute.string().find(',') != std::string::npos) {
    return Status(StatusCode::kInvalidArgument,
                  "Cyclone DDS config path must not contain ',': '" + path + "'");
  }
  *config = "file://" + absolute.string();
  *origin = absolute.string();
  return Status::Ok();
}

}  // namespace

std::string ClientPartition(const std::string& tile, const std::string& client_id) {
  std::string partition = tile + "/client/";
  for (const char c : client_id) {
    const auto byte = static_cast<unsigned char>(c);
    if ((byte >= 'a' && byte <= 'z') || (byte >= 'A' && byte <= 'Z') ||
        (byte >= '0' && byte <= '9') || byte == '_' || byte == '.' || byte == '-') {
      partition += c;
    } else {
      char escaped[4];
      std::snprintf(escaped, sizeof(escaped), "%%%02X", byte);
      partition += escaped;
    }
  }
  return partition;
}

std::string EveryClientPartition(const std::string& tile) { return tile + "/client/*"; }

// ---------------------------------------------------------------------------------------------
// Participant

Result<std::unique_ptr<Participant>> Participant::Create(int domain_id,
                                                         const std::string& config_path) {
  if (domain_id < 0 || domain_id > kMaxDomainId) {
    return Result<std::unique_ptr<Participant>>(
        StatusCode::kInvalidArgument, "DDS domain id " + std::to_string(domain_id) +
                                          " is outside 0.." + std::to_string(kMaxDomainId));
  }
  std::string config, origin;
  if (Status status = ResolveConfig(config_path, &config, &origin); !status.ok()) return status;
  if (Status status = AcquireDomain(domain_id, config, origin); !status.ok()) return status;

  // From here the destructor releases whatever was acquired.
  std::unique_ptr<Participant> participant(new Participant(domain_id, origin));
  participant->shares_domain_ = true;
  participant->participant_ =
      dds_create_participant(static_cast<dds_domainid_t>(domain_id), nullptr, nullptr);
  if (participant->participant_ < 0) {
    const dds_return_t rc = participant->participant_;
    participant->participant_ = 0;
    return Status(StatusCode::kUnavailable, DdsError("dds_create_participant", rc));
  }
  for (const StreamSpec& stream : kStreams) {
    QosPtr qos = MakeQos(stream.kind);
    const dds_entity_t topic =
        dds_create_topic(participant->participant_, &paintbrush_wire_Envelope_desc, stream.topic,
                         qos.get(), nullptr);
    // DDS Security's permissions may allow this participant only some topics: the others stay
    // unset, and a writer or reader of them is refused.
    if (topic == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) continue;
    if (topic < 0) {
      return Status(StatusCode::kInternal, std::string("topic ") + stream.topic + ": " +
                                               DdsError("dds_create_topic", topic));
    }
    participant->topics_[StreamIndex(stream.kind)] = topic;
  }
  return participant;
}

Participant::~Participant() {
  if (participant_ > 0) dds_delete(participant_);  // and with it topics, writers and readers
  if (shares_domain_) ReleaseDomain(domain_id_);
}

int32_t Participant::TopicOf(MessageKind kind) const { return topics_[StreamIndex(kind)]; }

std::string Participant::Guid() const {
  dds_guid_t guid{};
  if (dds_get_guid(participant_, &guid) != DDS_RETCODE_OK) return "";
  return GuidText(guid);
}

// ---------------------------------------------------------------------------------------------
// EnvelopeWriter

Result<std::unique_ptr<EnvelopeWriter>> EnvelopeWriter::Create(const Participant& participant,
                                                               MessageKind kind,
                                                               const std::string& partition) {
  if (HasNul(partition)) {
    return Result<std::unique_ptr<EnvelopeWriter>>(StatusCode::kInvalidArgument,
                                                   "DDS partition contains a NUL byte");
  }
  if (participant.TopicOf(kind) == 0) return NotPermitted(kind, "publish");
  QosPtr publisher_qos = MakePartitionQos(partition);
  const dds_entity_t publisher =
      dds_create_publisher(participant.participant_, publisher_qos.get(), nullptr);
  if (publisher < 0) {
    return Status(StatusCode::kUnavailable, DdsError("dds_create_publisher", publisher));
  }
  QosPtr qos = MakeQos(kind);
  const dds_entity_t writer =
      dds_create_writer(publisher, participant.TopicOf(kind), qos.get(), nullptr);
  if (writer < 0) {
    dds_delete(publisher);
    if (writer == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) return NotPermitted(kind, "publish");
    return Status(StatusCode::kInternal, DdsError("dds_create_writer", writer));
  }
  // Waitsets that the writer is attached to wake on matching changes only.
  dds_set_status_mask(writer, DDS_PUBLICATION_MATCHED_STATUS);
  return std::unique_ptr<EnvelopeWriter>(new EnvelopeWriter(kind, publisher, writer));
}

EnvelopeWriter::~EnvelopeWriter() { dds_delete(publisher_); }

Status EnvelopeWriter::Write(const Envelope& envelope) {
  if (HasNul(envelope.session_id) || HasNul(envelope.client_id)) {
    return Status(StatusCode::kInvalidArgument, "envelope ids must not contain NUL bytes");
  }
  if (envelope.payload.size() >= std::numeric_limits<uint32_t>::max()) {
    return Status(StatusCode::kInvalidArgument,
                  "payload of " + std::to_string(envelope.payload.size()) + " bytes is too large");
  }
  // The sample borrows the strings' memory: Cyclone serializes straight from it and frees nothing
  // (_release = false), so the payload is copied once, into the serialized message.
  paintbrush_wire_Envelope sample{};
  sample.session_id = const_cast<char*>(envelope.session_id.c_str());
  sample.client_id = const_cast<char*>(envelope.client_id.c_str());
  sample.seq = envelope.seq;
  sample.stamp_ns = envelope.stamp_ns;
  sample.kind = envelope.kind;
  sample.payload._length = static_cast<uint32_t>(envelope.payload.size());
  sample.payload._maximum = sample.payload._length;
  sample.payload._buffer = reinterpret_cast<uint8_t*>(const_cast<char*>(envelope.payload.data()));
  sample.payload._release = false;
  const dds_return_t rc = dds_write(writer_, &sample);
  if (rc == DDS_RETCODE_OK) return Status::Ok();
  if (rc == DDS_RETCODE_TIMEOUT) {
    return Status(StatusCode::kTimeout, std::string("write to ") + TopicName(kind_) +
                                            " blocked too long: readers are not acknowledging");
  }
  // A bad handle, or no DDS at all (precondition): the participant was deleted before the writer.
  if (rc == DDS_RETCODE_BAD_PARAMETER || rc == DDS_RETCODE_ALREADY_DELETED ||
      rc == DDS_RETCODE_PRECONDITION_NOT_MET) {
    return Status(StatusCode::kUnavailable, DdsError("dds_write", rc) + " (participant deleted?)");
  }
  return Status(StatusCode::kInternal, DdsError("dds_write", rc));
}

int EnvelopeWriter::MatchedReaders() const {
  dds_publication_matched_status_t status{};
  if (dds_get_publication_matched_status(writer_, &status) < 0) return 0;
  return static_cast<int>(status.current_count);
}

bool EnvelopeWriter::WaitForReaders(int count, double timeout_s) {
  return WaitForCount(writer_, count, timeout_s, [this] { return MatchedReaders(); });
}

Status EnvelopeWriter::Flush(double timeout_s) {
  const dds_return_t rc = dds_wait_for_acks(writer_, ToDuration(timeout_s));
  if (rc == DDS_RETCODE_OK) return Status::Ok();
  if (rc == DDS_RETCODE_TIMEOUT) {
    return Status(StatusCode::kTimeout, std::string("readers of ") + TopicName(kind_) +
                                            " did not acknowledge everything in time");
  }
  return Status(StatusCode::kUnavailable, DdsError("dds_wait_for_acks", rc));
}

// ---------------------------------------------------------------------------------------------
// EnvelopeReader

// The writers a reader has matched: whose participant each is (looked up once per writer, on
// first use) and whether its liveliness lease holds (kept by a listener on Cyclone's thread).
struct EnvelopeReader::Writers {
  std::mutex mutex;
  std::map<dds_instance_handle_t, std::string> participant;  // by publication handle
  std::map<dds_instance_handle_t, bool> alive;               // by publication handle
  // Set (release) once this object is built, before Cyclone gets its address; the listener reads
  // it (acquire) first. Cyclone hands the address to its own thread through its own, uninstrumented
  // synchronisation, which ThreadSanitizer cannot see: this pair is the ordering it can.
  std::atomic<bool> published{false};

  static void OnLiveliness(dds_entity_t, const dds_liveliness_changed_status_t status, void* arg) {
    auto* writers = static_cast<Writers*>(arg);
    if (!writers->published.load(std::memory_order_acquire)) return;  // never: set before
    std::lock_guard<std::mutex> lock(writers->mutex);
    if (status.alive_count_change > 0) {
      writers->alive[status.last_publication_handle] = true;
    } else if (status.not_alive_count_change > 0) {
      writers->alive[status.last_publication_handle] = false;
    } else if (status.alive_count_change < 0) {
      writers->alive.erase(status.last_publication_handle);  // deleted
    }
  }
};

EnvelopeReader::EnvelopeReader(MessageKind kind, int32_t subscriber, int32_t reader,
                               int32_t read_condition, std::string only_client_id,
                               std::unique_ptr<Writers> writers)
    : kind_(kind),
      subscriber_(subscriber),
      reader_(reader),
      read_condition_(read_condition),
      only_client_id_(std::move(only_client_id)),
      writers_(std::move(writers)) {}

std::string EnvelopeReader::WriterOf(uint64_t publication_handle) const {
  {
    std::lock_guard<std::mutex> lock(writers_->mutex);
    if (auto it = writers_->participant.find(publication_handle);
        it != writers_->participant.end()) {
      return it->second;
    }
  }
  dds_builtintopic_endpoint_t* endpoint =
      dds_get_matched_publication_data(reader_, publication_handle);
  if (endpoint == nullptr) return "";
  std::string participant = GuidText(endpoint->participant_key);
  dds_builtintopic_free_endpoint(endpoint);
  std::lock_guard<std::mutex> lock(writers_->mutex);
  writers_->participant[publication_handle] = participant;
  return participant;
}

int EnvelopeReader::AliveWritersOf(const std::string& writer) const {
  std::vector<dds_instance_handle_t> alive;
  {
    std::lock_guard<std::mutex> lock(writers_->mutex);
    for (const auto& [handle, is_alive] : writers_->alive) {
      if (is_alive) alive.push_back(handle);
    }
  }
  int count = 0;
  for (dds_instance_handle_t handle : alive) count += WriterOf(handle) == writer;
  return count;
}

Result<std::unique_ptr<EnvelopeReader>> EnvelopeReader::Create(const Participant& participant,
                                                               MessageKind kind,
                                                               const std::string& partition,
                                                               const std::string& only_client_id) {
  if (HasNul(partition) || HasNul(only_client_id)) {
    return Result<std::unique_ptr<EnvelopeReader>>(
        StatusCode::kInvalidArgument, "DDS partition or client id filter contains a NUL byte");
  }
  if (participant.TopicOf(kind) == 0) return NotPermitted(kind, "subscribe to");
  QosPtr subscriber_qos = MakePartitionQos(partition);
  const dds_entity_t subscriber =
      dds_create_subscriber(participant.participant_, subscriber_qos.get(), nullptr);
  if (subscriber < 0) {
    return Status(StatusCode::kUnavailable, DdsError("dds_create_subscriber", subscriber));
  }
  QosPtr qos = MakeQos(kind);
  auto writers = std::make_unique<Writers>();
  writers->published.store(true, std::memory_order_release);
  dds_listener_t* listener = dds_create_listener(nullptr);
  dds_lset_liveliness_changed_arg(listener, &Writers::OnLiveliness, writers.get(), true);
  const dds_entity_t reader =
      dds_create_reader(subscriber, participant.TopicOf(kind), qos.get(), listener);
  dds_delete_listener(listener);
  if (reader < 0) {
    dds_delete(subscriber);
    if (reader == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) return NotPermitted(kind, "subscribe to");
    return Status(StatusCode::kInternal, DdsError("dds_create_reader", reader));
  }
  // Attached to a waitset, the reader itself wakes on matching changes only; data is waited for
  // with a read condition.
  dds_set_status_mask(reader, DDS_SUBSCRIPTION_MATCHED_STATUS);
  const dds_entity_t condition = dds_create_readcondition(reader, DDS_ANY_STATE);
  if (condition < 0) {
    dds_delete(subscriber);
    return Status(StatusCode::kInternal, DdsError("dds_create_readcondition", condition));
  }
  return std::unique_ptr<EnvelopeReader>(
      new EnvelopeReader(kind, subscriber, reader, condition, only_client_id, std::move(writers)));
}

EnvelopeReader::~EnvelopeReader() {
  // Returns once no listener call runs and none can start. Taking the writers' lock once orders
  // the listener's last writes before the maps are destroyed where ThreadSanitizer can see it
  // (Cyclone's own wait for its listeners is uninstrumented).
  dds_delete(subscriber_);
  const std::lock_guard<std::mutex> lock(writers_->mutex);
}

std::vector<Envelope> EnvelopeReader::Take(size_t max, std::vector<Envelope>* ended,
                                           const KeepFn& keep) {
  constexpr size_t kBatch = 64;
  std::vector<Envelope> taken;
  while (taken.size() < max) {
    const size_t want = std::min(kBatch, max - taken.size());
    void* samples[kBatch] = {};  // samples[0] == nullptr: Cyclone lends the sample memory
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(reader_, samples, infos, want, static_cast<uint32_t>(want));
    if (n <= 0) break;
    for (dds_return_t i = 0; i < n; ++i) {
      const auto* sample = static_cast<const paintbrush_wire_Envelope*>(samples[i]);
      const char* client_id = sample->client_id != nullptr ? sample->client_id : "";
      if (!only_client_id_.empty() && only_client_id_ != client_id) {
        if (infos[i].valid_data) discarded_.fetch_add(1, std::memory_order_relaxed);
        continue;
      }
      if (!infos[i].valid_data) {
        // An instance state change carries the key only: the instance's writers are gone.
        if (ended != nullptr && infos[i].instance_state != DDS_IST_ALIVE) {
          Envelope& gone = ended->emplace_back();
          gone.session_id = sample->session_id != nullptr ? sample->session_id : "";
          gone.client_id = client_id;
        }
        continue;
      }
      Envelope& envelope = taken.emplace_back();
      envelope.session_id = sample->session_id != nullptr ? sample->session_id : "";
      envelope.client_id = client_id;
      envelope.seq = sample->seq;
      envelope.stamp_ns = sample->stamp_ns;
      envelope.kind = sample->kind;
      envelope.writer = WriterOf(infos[i].publication_handle);
      if (keep && !keep(envelope)) {
        taken.pop_back();
        continue;
      }
      if (sample->payload._buffer != nullptr) {
        envelope.payload.assign(reinterpret_cast<const char*>(sample->payload._buffer),
                                sample->payload._length);
      }
    }
    dds_return_loan(reader_, samples, n);
    if (static_cast<size_t>(n) < want) break;  // the cache is empty
  }
  return taken;
}

bool EnvelopeReader::WaitForData(double timeout_s) {
  // A waitset per call keeps concurrent waits independent; the read condition is shared.
  const dds_entity_t waitset = dds_create_waitset(dds_get_participant(reader_));
  if (waitset < 0) return false;
  dds_waitset_attach(waitset, read_condition_, 0);
  const dds_return_t triggered = dds_waitset_wait(waitset, nullptr, 0, ToDuration(timeout_s));
  dds_delete(waitset);
  return triggered > 0;
}

int EnvelopeReader::MatchedWriters() const {
  dds_subscription_matched_status_t status{};
  if (dds_get_subscription_matched_status(reader_, &status) < 0) return 0;
  return static_cast<int>(status.current_count);
}

bool EnvelopeReader::WaitForWriters(int count, double timeout_s) {
  return WaitForCount(reader_, count, timeout_s, [this] { return MatchedWriters(); });
}

uint64_t EnvelopeReader::SamplesLost() const {
  dds_sample_lost_status_t status{};
  if (dds_get_sample_lost_status(reader_, &status) < 0) return 0;
  return status.total_count;
}

uint64_t EnvelopeReader::SamplesRejected() const {
  dds_sample_rejected_status_t status{};
  if (dds_get_sample_rejected_status(reader_, &status) < 0) return 0;
  return status.total_count;
}

int EnvelopeReader::AliveWriters() const {
  dds_liveliness_changed_status_t status{};
  if (dds_get_liveliness_changed_status(reader_, &status) < 0) return 0;
  return static_cast<int>(status.alive_count);
}

}  // namespace paintbrush::transport
