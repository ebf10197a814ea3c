// MapServiceInterface over DDS: what paintbrush-client and integration tests use to talk to a
// paintbrush-server in another process.
#pragma once

#include <array>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <utility>

#include "common/build_time_scale.h"
#include "common/transport/dds_transport.h"
#include "common/transport/map_service.h"
#include "proto/session.pb.h"
#include "proto/transport_options.pb.h"

namespace paintbrush {

// NOT thread safe: one caller at a time (one client's request/answer sequence).
//
// A vanished server (killed, crashed, unplugged) is noticed through the liveliness of its stats
// writer (transport::kServerStatsLeaseS): a call waiting for an answer returns UNAVAILABLE once the
// lease has run out, instead of waiting out the reply timeout. With resume enabled, that call
// instead waits for a server to come back, rejoins with the same role and sends its message
// again. Every answer carries the server's map epoch; a new one means the map was reset.
class RemoteMapService : public MapServiceInterface {
 public:
  // What the connection tells its user: the server vanished, came back, the map was reset.
  using Notify = std::function<void(const std::string& notice)>;

  // Joins the domain and waits up to connect_timeout_s for the server's readers and writers.
  // UNAVAILABLE when no server shows up in time.
  static Result<std::unique_ptr<RemoteMapService>> Connect(const proto::TransportOptions& transport,
                                                           const std::string& session_id,
                                                           const std::string& client_id,
                                                           double connect_timeout_s);

  FrameReply SubmitFrame(const proto::DepthFrame& frame) override;
  Result<proto::RaycastView> RequestView(const proto::ViewRequest& request) override;
  // ServerStats published after this call (waits up to 3 s; then the newest one seen).
  Result<proto::ServerStats> GetStats() override;
  // On the commands stream (reliable, keep-all); waits for the answer.
  Status SendCommand(const proto::Command& command) override;
  // Joins the session with `role` (a shared session has several members) and waits for the
  // answer. While this object lives, the membership stream's liveliness tells the server that the
  // client is there; a rejoin under the same ids gets the member's state back. The join's answer
  // pins the server: from then on statuses, views and stats of any other DDS participant are
  // ignored (counted in ForgedIgnored) and only the pinned server's stats writer keeps the server
  // alive (docs/security.md says what this protects against).
  // `request` carries a viewer's extra wishes (max_kbps, follow); its role is `role`.
  Status Join(proto::MemberRole role, const proto::Membership& request = {});
  // The session token the join carries (docs/protocol.md, "Session ownership"); empty: none.
  void set_session_token(std::string token) { session_token_ = std::move(token); }
  // The server's participant (Envelope::writer) pinned by the join; empty before.
  const std::string& server_writer() const { return server_writer_; }
  // Envelopes on the server-to-client streams that another participant wrote, dropped.
  uint64_t ForgedIgnored() const { return forged_ignored_; }
  // Leaves the session: the server drops the member and its state.
  Status Leave();
  // Waits until the server has acknowledged every command written (before exiting).
  Status FlushCommands(double timeout_s) {
    if (!writers_[transport::StreamIndex(transport::MessageKind::kCommand)]) return Status::Ok();
    return WriterOf(transport::MessageKind::kCommand).Flush(timeout_s);
  }

  // How long to wait for an answer to one message.
  void set_reply_timeout_s(double seconds) { reply_timeout_s_ = seconds; }
  // After the server vanished, wait up to `timeout_s` for a server (0: do not, the default),
  // rejoin and resend the message that was in flight. `notify` (may be empty) hears about it.
  void set_resume(double timeout_s, Notify notify) {
    resume_timeout_s_ = timeout_s;
    notify_ = std::move(notify);
  }
  // True once a server was seen alive and its liveliness lease has since run out (until resumed).
  bool ServerVanished();
  // The map epoch of the newest answer (0 before the first); how often it changed to a new one.
  uint64_t map_epoch() const { return map_epoch_; }
  int map_resets() const { return map_resets_; }
  // Sends an envelope as given (ids, kind and payload unchecked) on the stream of `stream_kind`
  // (one the server reads, else INVALID_ARGUMENT) and waits for the server's Status about it.
  // For tests and tools that probe the server's edge.
  Result<proto::Status> SendRawAndWait(transport::MessageKind stream_kind,
                                       const transport::Envelope& envelope);

 private:
  RemoteMapService(std::string session_id, std::string client_id)
      : session_id_(std::move(session_id)), client_id_(std::move(client_id)) {}
  // A writer for every stream the server reads, a reader for every other one.
  Status OpenStreams(const std::string& partition);
  // Waits until the server's side of every volatile stream has matched.
  bool WaitForServer(double timeout_s);
  transport::Envelope MakeEnvelope(transport::MessageKind kind, std::string payload);
  transport::EnvelopeWriter& WriterOf(transport::MessageKind kind) {
    return *writers_[transport::StreamIndex(kind)];
  }
  // Writes on a stream the server reads; PERMISSION_DENIED when this participant may not.
  Status Write(transport::MessageKind kind, const transport::Envelope& envelope);
  transport::EnvelopeReader& ReaderOf(transport::MessageKind kind) {
    return *readers_[transport::StreamIndex(kind)];
  }
  // Drains the readers into the pending maps.
  void Drain();
  // A Status answers the envelope of its (kind, seq): sequence numbers are per stream.
  using AnswerKey = std::pair<int32_t, uint64_t>;
  static AnswerKey AnswerKeyOf(const transport::Envelope& e) { return {e.kind, e.seq}; }
  // Waits for the Status about `about`.
  Result<proto::Status> WaitStatus(const transport::Envelope& about);
  // Waits for the view with `view_id` that answers the envelope numbered `answers_seq` (so never
  // one an earlier process of this client id was sent), or a refusal of `error_of` (none when
  // nullopt).
  Result<proto::RaycastView> WaitView(uint64_t view_id, bool after_frame, uint64_t answers_seq,
                                      std::optional<AnswerKey> error_of);
  // One attempt of each call, without resuming.
  FrameReply SubmitFrameOnce(const proto::DepthFrame& frame);
  Result<proto::RaycastView> RequestViewOnce(const proto::ViewRequest& request);
  Status SendCommandOnce(const transport::Envelope& envelope);
  // UNAVAILABLE naming the lease, for calls that found the server gone.
  Status VanishedStatus() const;
  // After a call failed with `failure`: true when the server had vanished and a server is back
  // (rejoined), so the call may be sent again; false leaves `failure` as the answer (or, when
  // no server came back in time, replaces it with why).
  bool Resumed(Status* failure);
  // Waits for a server (its streams matched, its stats writer alive) and rejoins.
  Status AwaitServer(double timeout_s);
  // False (and counted) for an envelope that is not the pinned server's.
  bool FromServer(const transport::Envelope& envelope);
  // Records the epoch an answer carries; a new one after the first is a map reset.
  void NoteEpoch(uint64_t epoch);
  void Tell(const std::string& notice) const {
    if (notify_) notify_(notice);
  }

  const std::string session_id_, client_id_;
  double reply_timeout_s_ = 10.0 * kBuildTimeScale;  // longer in a sanitized build
  double resume_timeout_s_ = 0;
  Notify notify_;
  // The next sequence number per stream (by stream index): each stream's envelopes are numbered
  // 1, 2, 3... from a base, so that the server counts what the transport dropped on each.
  std::array<uint64_t, transport::kStreamCount> next_seq_{};
  // Liveliness of the server's stats writer: seen alive at least once; lost since.
  bool server_seen_alive_ = false, server_vanished_ = false;
  // The role of the last successful join, sent again on resuming.
  std::optional<proto::MemberRole> joined_role_;
  std::string session_token_;
  std::string server_writer_;  // pinned by the join's answer
  // Why a stream the server reads has no writer (DDS Security permissions), by stream index.
  std::array<std::string, transport::kStreamCount> unpermitted_;
  uint64_t forged_ignored_ = 0;
  std::map<AnswerKey, std::string> status_writers_;  // who wrote statuses_
  uint64_t map_epoch_ = 0;
  int map_resets_ = 0;
  std::set<uint64_t> epochs_seen_;  // answers of a vanished server may still trickle in
  std::unique_ptr<transport::Participant> participant_;
  // By stream index: writers of the Audience::kServer streams, readers of the others (those of
  // Audience::kOneClient read this client's partition and keep only its envelopes).
  std::array<std::unique_ptr<transport::EnvelopeWriter>, transport::kStreamCount> writers_;
  std::array<std::unique_ptr<transport::EnvelopeReader>, transport::kStreamCount> readers_;
  std::map<AnswerKey, proto::Status> statuses_;  // by the envelope they answer
  // By (after_frame, request id, answers_seq).
  std::map<std::tuple<bool, uint64_t, uint64_t>, proto::RaycastView> views_pending_;
  std::optional<proto::ServerStats> latest_stats_;
  int64_t latest_stats_stamp_ns_ = 0;  // when the server published latest_stats_
};

}  // namespace paintbrush
