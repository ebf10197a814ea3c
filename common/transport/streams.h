// The streams of Paintbrush, one row each in kStreams: the message kind an envelope carries, its
// DDS topic, who reads it, and its QoS. Topics, writers and readers take their QoS from the row,
// so both ends of a stream always match; the DDS side of client and server creates one writer or
// reader per row. A new message is a proto message, a MessageKind with its row, and its handler.
// The static_asserts below fail the build when the enum and the table disagree.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <iterator>
#include <limits>
#include <string_view>

#include "common/build_time_scale.h"

namespace paintbrush::transport {

// What an envelope's payload is; the wire value is the envelope's int32 `kind`. Each kind travels
// on its own stream, the row of kStreams at index kind - 1.
enum class MessageKind : int32_t {
  kDepthFrame = 1,   // proto DepthFrame
  kViewRequest = 2,  // proto ViewRequest
  kRaycastView = 3,  // proto RaycastView
  kStatus = 4,       // proto Status: an error or an acknowledgement of one client message
  kServerStats = 5,  // proto ServerStats
  kCommand = 6,      // proto Command: strokes, labels, modes, views, renames
  kMembership = 7,   // proto Membership: a join (with a role) or a leave of the session
  kMapBlock = 8,     // proto MapBlock: one mesh block of the map (instance key: the block)
  kDetections = 9,   // proto Detections: what a robot's detectors found in one scan
  kObjects = 10,     // proto ObjectLayer: the server's object layer (one instance)
  kEnd,              // not a kind: one past the last
};

// Who takes a stream's envelopes.
enum class Audience {
  kServer,  // written by clients, read by the server
  // Written by the server, read by the client its key names: in a partition of that client only
  // (ClientPartition, common/transport/dds_transport.h); a reader also discards other clients'.
  kOneClient,
  kEveryClient,  // written by the server, read by every client
  kViewers,      // written by the server, read only by viewers (paintbrush-viewer), not clients
};
enum class Reliability { kReliable, kBestEffort };
// kTransientLocal: a reader that matches late still gets the writer's history.
enum class Durability { kVolatile, kTransientLocal };

// keep_last value for a keep-all history: a reader keeps every sample until taken, and a writer
// whose readers do not acknowledge blocks in Write (then times out).
inline constexpr int32_t kKeepAll = 0;
// lease_s value for no liveliness lease.
inline constexpr double kNoLease = std::numeric_limits<double>::infinity();
// Lease of the server stats writer: a reader sees AliveWriters() fall this long after a crash
// (so a client notices a vanished server well inside 2 s). A sanitized build stretches it.
inline constexpr double kServerStatsLeaseS = 1.0 * kBuildTimeScale;
// Lease of a client's membership writer: the server notices a vanished client this long after it
// stopped (well inside the 2 s a shared session allows). A sanitized build stretches it.
inline constexpr double kMembershipLeaseS = 1.0 * kBuildTimeScale;

// One stream. Volatile readers miss what was written before they matched: wait for matching.
struct StreamSpec {
  MessageKind kind;
  const char* kind_name;  // "DEPTH_FRAME", for logs and error replies
  const char* topic;      // DDS topic name
  Audience audience;
  Reliability reliability;
  double max_blocking_s;  // how long a reliable Write may wait for readers to acknowledge
  int32_t keep_last;      // history depth per instance (session, client), or kKeepAll
  Durability durability;
  double lease_s;  // automatic liveliness lease, or kNoLease
};

// clang-format off
inline constexpr StreamSpec kStreams[] = {
  // kind, kind_name, topic, audience,
  //  reliability, max_blocking_s, keep_last, durability, lease_s
  // A slow server fuses the latest frames of each client.
  {MessageKind::kDepthFrame, "DEPTH_FRAME", "pb_frames", Audience::kServer,
   Reliability::kReliable, 1.0, 2, Durability::kVolatile, kNoLease},
  {MessageKind::kViewRequest, "VIEW_REQUEST", "pb_view_requests", Audience::kServer,
   Reliability::kReliable, 1.0, 4, Durability::kVolatile, kNoLease},
  // A client only wants its newest view. The server's writer of a client's partition appears
  // when the client is admitted: what it writes before the client's reader matched waits in its
  // history (transient-local), so a first answer is not lost to discovery.
  {MessageKind::kRaycastView, "RAYCAST_VIEW", "pb_views", Audience::kOneClient,
   Reliability::kReliable, 1.0, 1, Durability::kTransientLocal, kNoLease},
  // Error replies survive short bursts (and, as views, the client's reader matching late).
  {MessageKind::kStatus, "STATUS", "pb_status", Audience::kOneClient,
   Reliability::kReliable, 1.0, 64, Durability::kTransientLocal, kNoLease},
  // A late reader gets the last stats; AliveWriters() drops when the server is gone.
  {MessageKind::kServerStats, "SERVER_STATS", "pb_server_stats", Audience::kEveryClient,
   Reliability::kReliable, 1.0, 1, Durability::kTransientLocal, kServerStatsLeaseS},
  // Commands and strokes are never dropped.
  {MessageKind::kCommand, "COMMAND", "pb_commands", Audience::kServer,
   Reliability::kReliable, 2.0, kKeepAll, Durability::kVolatile, kNoLease},
  // The newest join or leave per client; the lease tells the server when a client is gone.
  {MessageKind::kMembership, "MEMBERSHIP", "pb_members", Audience::kServer,
   Reliability::kReliable, 1.0, 1, Durability::kVolatile, kMembershipLeaseS},
  // The newest mesh of each block (the envelope's client_id names the block); a late viewer
  // gets the whole map once, then only changes.
  {MessageKind::kMapBlock, "MAP_BLOCK", "pb_map_blocks", Audience::kViewers,
   Reliability::kReliable, 1.0, 1, Durability::kTransientLocal, kNoLease},
  // A robot's detections per scan; admission limits their rate, the newest few wait.
  {MessageKind::kDetections, "DETECTIONS", "pb_detections", Audience::kServer,
   Reliability::kReliable, 1.0, 8, Durability::kVolatile, kNoLease},
  // The newest object layer; a late member or viewer gets it at once.
  {MessageKind::kObjects, "OBJECT_LAYER", "pb_objects", Audience::kEveryClient,
   Reliability::kReliable, 1.0, 1, Durability::kTransientLocal, kNoLease},
};
// clang-format on

inline constexpr size_t kStreamCount = std::size(kStreams);

// Index of a kind's row in kStreams (and of per-stream arrays). `kind` must be a MessageKind value.
constexpr size_t StreamIndex(MessageKind kind) { return static_cast<size_t>(kind) - 1; }
constexpr const StreamSpec& StreamOf(MessageKind kind) { return kStreams[StreamIndex(kind)]; }

// True for the values of MessageKind; the network can send any int32.
constexpr bool IsKnownKind(int32_t kind) {
  return kind >= 1 && kind < static_cast<int32_t>(MessageKind::kEnd);
}
// "DEPTH_FRAME", "VIEW_REQUEST", ...; "UNKNOWN" for a value outside the enum.
constexpr const char* KindName(MessageKind kind) {
  return IsKnownKind(static_cast<int32_t>(kind)) ? StreamOf(kind).kind_name : "UNKNOWN";
}
// The DDS topic name of a kind's stream, e.g. "pb_frames".
constexpr const char* TopicName(MessageKind kind) { return StreamOf(kind).topic; }

// ---------------------------------------------------------------------------------------------
// Compile-time checks of the table.

namespace stream_checks {

constexpr bool RowsInKindOrder() {
  for (size_t i = 0; i < kStreamCount; ++i) {
    if (StreamIndex(kStreams[i].kind) != i) return false;
  }
  return true;
}

constexpr bool NamesUniqueAndSet() {
  for (size_t i = 0; i < kStreamCount; ++i) {
    const std::string_view kind(kStreams[i].kind_name), topic(kStreams[i].topic);
    if (kind.empty() || topic.empty()) return false;
    for (size_t j = i + 1; j < kStreamCount; ++j) {
      if (kind == kStreams[j].kind_name || topic == kStreams[j].topic) return false;
    }
  }
  return true;
}

constexpr bool QosPlausible() {
  return std::ranges::all_of(kStreams, [](const StreamSpec& s) {
    // A keep-all history kept for late readers would grow without bound.
    return s.keep_last >= 0 && s.max_blocking_s > 0 && s.lease_s > 0 &&
           !(s.keep_last == kKeepAll && s.durability == Durability::kTransientLocal);
  });
}

// The server creates a client's writers of its one-client streams only once it knows the client,
// after the client's readers exist: only a transient-local writer hands them what it wrote first.
constexpr bool OneClientStreamsKeepTheirHistory() {
  return std::ranges::all_of(kStreams, [](const StreamSpec& s) {
    return s.audience != Audience::kOneClient || s.durability == Durability::kTransientLocal;
  });
}

}  // namespace stream_checks

static_assert(kStreamCount == static_cast<size_t>(MessageKind::kEnd) - 1,
              "kStreams needs exactly one row per MessageKind");
static_assert(stream_checks::RowsInKindOrder(),
              "kStreams rows must be in MessageKind order (row i is kind i + 1)");
static_assert(stream_checks::NamesUniqueAndSet(),
              "every stream needs its own non-empty kind name and topic");
static_assert(stream_checks::QosPlausible(),
              "stream QoS: keep_last >= 0, blocking time and lease > 0, no transient keep-all");
static_assert(stream_checks::OneClientStreamsKeepTheirHistory(),
              "Audience::kOneClient streams must be transient-local (their writers come late)");

}  // namespace paintbrush::transport
