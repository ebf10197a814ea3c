// The server's DDS side: reads every client-to-server stream of the stream table
// (common/transport/streams.h), validates envelopes at the edge, hands each message to its handler
// (which calls the MapServer), and answers each client in its own partition (views, statuses:
// writers per admitted client, transport::ClientPartition, docs/protocol.md). Publishes
// ServerStats periodically, and the map's mesh blocks as the background mesher makes them. Every
// status, view and stats message carries the map epoch, a random id chosen when the frontend
// starts, so that a client that resumes sees that the map was reset.
#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/transport/dds_transport.h"
#include "common/transport/instance_gate.h"
#include "proto/objects.pb.h"
#include "proto/server_options.pb.h"
#include "proto/transport_options.pb.h"
#include "server/frame_queue.h"
#include "server/map_server.h"
#include "server/mesh/mesh_streamer.h"
#include "server/sequence_gaps.h"

namespace google::protobuf {
class MessageLite;
}

namespace paintbrush::server {

// Owns one thread per stream it reads, the frame workers (frames of different clients fuse at
// once, slice by slice; a client's newest frame waits in a FrameQueue) and the stats thread; the
// destructor stops and joins them.
// Thread safe: nothing is called on it after construction but the destructor.
class DdsFrontend {
 public:
  // Reads options.transport, stats_period_ms and frame_workers.
  static Result<std::unique_ptr<DdsFrontend>> Create(MapServer* server,
                                                     const proto::ServerOptions& options);
  ~DdsFrontend();
  DdsFrontend(const DdsFrontend&) = delete;
  DdsFrontend& operator=(const DdsFrontend&) = delete;
  // The background mesher's figures (zeros when mesh blocks are off).
  mesh::MeshStreamerStats MeshStats() const {
    return mesh_streamer_ ? mesh_streamer_->Stats() : mesh::MeshStreamerStats{};
  }
  std::map<std::string, mesh::ViewerStreamStats> ViewerStreamStats() const {
    return viewer_streams_ ? viewer_streams_->Stats()
                           : std::map<std::string, mesh::ViewerStreamStats>{};
  }

 private:
  // What the server does with one envelope that passed CheckEnvelope (handlers own it).
  using Handler = void (DdsFrontend::*)(transport::Envelope envelope);
  struct HandlerRow {
    transport::MessageKind kind;
    Handler handle;
    // False for the stream a client joins on: its envelopes need valid ids, not membership.
    bool needs_member;
    // What the server does when a client's writers of this stream are all gone (nullptr: nothing);
    // the envelope carries the ids only.
    Handler on_gone;
  };
  // One row per Audience::kServer stream, checked against the stream table at compile time.
  static const HandlerRow kHandlers[];

  // One client's writers of the Audience::kOneClient streams, in the client's own partition.
  struct ClientChannel {
    std::array<std::unique_ptr<transport::EnvelopeWriter>, transport::kStreamCount> writers;
    std::string sender;                               // the participant whose messages they answer
    std::chrono::steady_clock::time_point last_used;  // guarded by channels_mutex_
  };

  DdsFrontend(MapServer* server, const proto::ServerOptions& options)
      : server_(server),
        max_payload_bytes_(options.transport().max_payload_bytes()),
        stats_period_ms_(options.stats_period_ms()),
        partition_(options.transport().partition()),
        channel_idle_s_(options.admission().client_idle_timeout_s()),
        map_epoch_(server->map_epoch() != 0 ? server->map_epoch() : NewMapEpoch()) {}
  // A random non-zero 64-bit id.
  static uint64_t NewMapEpoch();

  // A reader for every stream the server reads, a writer for every other one.
  Status OpenStreams(const std::string& partition);
  // The instance gate on the streams the server reads, from the new-client budgets.
  Status InstallGate(const proto::AdmissionOptions& admission);
  // Takes envelopes of `row.kind` until stopped; refuses bad envelopes, hands the rest on.
  void Serve(const HandlerRow& row);
  // Counts what the sequence number of an envelope read on `stream_kind`'s stream shows the
  // transport dropped from its sender.
  void NoteSequence(transport::MessageKind stream_kind, const transport::Envelope& envelope);
  // Fuses the frames of the FrameQueue until stopped.
  void FrameWorker();
  // One frame: parsed, fused (and its view rendered and sent), answered.
  void FuseFrame(const transport::Envelope& envelope);
  void StatsLoop();
  // Writes one mesh block on the map-blocks stream (its own DDS instance).
  void PublishBlock(const mesh::EncodedBlock& block);

  // The handlers. A frame goes into the FrameQueue, and one it replaces is answered.
  void OnDepthFrame(transport::Envelope envelope);
  void OnViewRequest(transport::Envelope envelope);
  void OnCommand(transport::Envelope envelope);
  void OnMembership(transport::Envelope envelope);
  void OnMemberGone(transport::Envelope ids);
  void OnDetections(transport::Envelope envelope);
  // Publishes the object layer on the objects stream when the server has a new snapshot due.
  void PublishObjectLayer();

  // Envelope-level checks (kind for the stream, payload size, ids, and the session binding for
  // rows that need a member).
  Status CheckEnvelope(const transport::Envelope& envelope, const HandlerRow& row);
  // Parses the payload into `message`; false after refusing and answering an unparsable one.
  bool Parse(const transport::Envelope& envelope, google::protobuf::MessageLite* message);
  // `objects`: an object query's answer.
  void Answer(const transport::Envelope& about, const Status& status,
              const std::vector<proto::LayerObject>& objects = {});
  // Stamps the map epoch into `view`, then sends it.
  void SendView(const transport::Envelope& about, proto::RaycastView* view);
  transport::Envelope ReplyTo(const transport::Envelope& about, transport::MessageKind kind,
                              std::string payload);
  // Writes `reply` (of an Audience::kOneClient stream) to the sender of `about` in its client's
  // partition, creating the client's writers there first when it has none (what they write before
  // the client's readers match waits in their transient-local history).
  Status WriteToClient(const transport::Envelope& reply, const transport::Envelope& about);
  // The writers of `client_id`'s partition for participant `sender`, created on first use and
  // anew when the client id has moved to another participant; null (logged) when DDS refuses.
  std::shared_ptr<ClientChannel> ChannelOf(const std::string& client_id, const std::string& sender);
  // Deletes the writers of clients not answered within the admission's client idle timeout, so
  // that they are bounded by the clients the new-client budgets admit in that time.
  void ForgetIdleChannels();
  transport::EnvelopeWriter& WriterOf(transport::MessageKind kind) {
    return *writers_[transport::StreamIndex(kind)];
  }

  MapServer* const server_;  // not owned; outlives this
  const uint64_t max_payload_bytes_;
  const int stats_period_ms_;
  const std::string partition_;  // the tile's; clients' partitions are under it
  const double channel_idle_s_;
  const uint64_t map_epoch_;
  // Drops samples of new client keys beyond each writer's budget inside DDS; destroyed after the
  // participant, whose topics call it.
  std::unique_ptr<transport::InstanceGate> gate_;
  std::unique_ptr<transport::Participant> participant_;
  // Guards channels_: each answered client's writers, by client id (destroyed before
  // participant_). A channel is used outside the lock through its shared_ptr.
  std::mutex channels_mutex_;
  std::map<std::string, std::shared_ptr<ClientChannel>> channels_;
  // By stream index: readers of the Audience::kServer streams, writers of the shared streams the
  // server writes (kEveryClient, kViewers); the kOneClient ones are per client (channels_).
  std::array<std::unique_ptr<transport::EnvelopeReader>, transport::kStreamCount> readers_;
  std::array<std::unique_ptr<transport::EnvelopeWriter>, transport::kStreamCount> writers_;
  std::atomic<uint64_t> next_seq_{1};
  std::atomic<bool> stop_{false};
  FrameQueue frames_;
  // By stream index, for the streams the server reads: each sender's numbering (used by the
  // stream's thread only), and the messages it showed missing (read by the stats thread).
  std::array<std::unique_ptr<SequenceGaps>, transport::kStreamCount> gaps_;
  std::array<std::atomic<uint64_t>, transport::kStreamCount> dropped_{};
  std::vector<std::thread> threads_;  // one per handler, the frame workers, the stats thread
  // Limited viewers' map-block streams, fed by the mesher (destroyed after it).
  std::unique_ptr<mesh::ViewerStreams> viewer_streams_;
  // The background mesher (when mesh blocks are enabled); destroyed first, before the writers.
  std::unique_ptr<mesh::MeshStreamer> mesh_streamer_;
};

}  // namespace paintbrush::server
