// libFuzzer target: a short sequence of envelopes (joins, frames, view requests, commands) taken
// as the server's DDS edge takes them (server/dds_frontend.cc): the envelope checks (kind for the
// stream, payload size, ids, the session binding), the payload parsed as its message, then the
// MapServer's own validation and, for what passes, a small map (frames fused, strokes labelled,
// views rendered). A fresh server per input keeps every crash reproducible from its input alone:
// `build-fuzz/bin/fuzz_server CRASH_FILE` replays it in a new process.
//
// Input: records of [selector byte][payload length, 2 bytes little-endian][payload]. Selector
// bits 0-1 pick the stream (frames, view requests, commands, members), bits 2-4 the ids (five
// well-formed pairs, an empty and a non-printable one), bit 5 a kind that does not belong.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "common/transport/streams.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/session.pb.h"
#include "proto/view.pb.h"
#include "server/map_server.h"

namespace {

using paintbrush::Status;
using paintbrush::StatusCode;
using paintbrush::server::ClientKey;
using paintbrush::server::MapServer;
using paintbrush::transport::MessageKind;

constexpr int kMaxRecords = 8;
constexpr size_t kMaxPayloadBytes = 1 << 16;

// Small limits, so that what passes is cheap: tiny frames and views, short strokes.
paintbrush::proto::ServerOptions SmallServerOptions() {
  paintbrush::proto::ServerOptions options = paintbrush::server::DefaultServerOptions();
  options.mutable_map()->set_voxel_size_m(0.1f);
  options.mutable_map()->set_num_threads(1);
  options.mutable_map()->set_max_depth_m(5);
  options.mutable_raycast()->set_max_range_m(5);
  options.set_max_frames_per_s_per_client(0);
  options.mutable_semantics()->set_update_period_ms(1);
  options.mutable_semantics()->set_max_classes(8);
  paintbrush::proto::AdmissionOptions* admission = options.mutable_admission();
  admission->set_max_frame_pixels(64 * 48);
  admission->set_max_view_pixels(64 * 48);
  admission->set_max_abs_coordinate_m(50);
  admission->set_max_stroke_points(64);
  admission->set_max_stroke_length_m(20);
  admission->set_max_label_voxel_visits(20000);
  admission->set_max_new_clients_per_s(1000);
  admission->set_max_view_requests_per_s_per_client(1000);
  return options;
}

struct StreamRow {
  MessageKind kind;
  bool needs_member;  // false for the membership stream, as in DdsFrontend's handler table
};
constexpr StreamRow kRows[] = {{MessageKind::kDepthFrame, true},
                               {MessageKind::kViewRequest, true},
                               {MessageKind::kCommand, true},
                               {MessageKind::kMembership, false}};

ClientKey IdsOf(int variant) {
  switch (variant) {
    case 5:
      return {"session-1", ""};
    case 6:
      return {"session\x1b[2J", "client\x07"};
    case 7:
      return {std::string(129, 's'), "client-1"};
    default:
      return {"session-" + std::to_string(variant % 2), "client-" + std::to_string(variant)};
  }
}

// DdsFrontend::CheckEnvelope's checks, in its order.
Status CheckEnvelope(MapServer& server, const ClientKey& who, int32_t kind, const StreamRow& row,
                     const std::string& payload) {
  if (kind != static_cast<int32_t>(row.kind)) {
    return server.Refuse({StatusCode::kMalformedEnvelope, "kind does not belong on this stream"});
  }
  if (payload.size() > kMaxPayloadBytes) {
    return server.Refuse({StatusCode::kMalformedEnvelope, "payload too large"});
  }
  if (payload.empty()) return server.Refuse({StatusCode::kMalformedEnvelope, "payload is empty"});
  return row.needs_member ? server.CheckClient(who) : server.CheckIds(who);
}

// Parses the payload as the stream's message and hands it to the server, as the handlers do.
void Dispatch(MapServer& server, const ClientKey& who, const StreamRow& row,
              const std::string& payload) {
  switch (row.kind) {
    case MessageKind::kDepthFrame: {
      paintbrush::proto::DepthFrame frame;
      if (frame.ParseFromString(payload)) (void)server.SubmitFrame(who, frame);
      return;
    }
    case MessageKind::kViewRequest: {
      paintbrush::proto::ViewRequest request;
      if (request.ParseFromString(payload)) (void)server.RenderView(who, request);
      return;
    }
    case MessageKind::kCommand: {
      paintbrush::proto::Command command;
      if (command.ParseFromString(payload)) (void)server.ApplyCommand(who, command);
      return;
    }
    case MessageKind::kMembership: {
      paintbrush::proto::Membership membership;
      if (membership.ParseFromString(payload)) (void)server.ApplyMembership(who, membership);
      return;
    }
    default:
      return;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const paintbrush::proto::ServerOptions options = SmallServerOptions();
  MapServer server(options);
  size_t at = 0;
  for (int record = 0; record < kMaxRecords && at + 3 <= size; ++record) {
    const uint8_t selector = data[at];
    const size_t length = std::min<size_t>(data[at + 1] | (data[at + 2] << 8), size - at - 3);
    const std::string payload(reinterpret_cast<const char*>(data + at + 3), length);
    at += 3 + length;
    const StreamRow& row = kRows[selector & 3];
    const ClientKey who = IdsOf((selector >> 2) & 7);
    const int32_t kind = (selector & 0x20) ? static_cast<int32_t>(row.kind) + 1 + (selector >> 6)
                                           : static_cast<int32_t>(row.kind);
    if (!CheckEnvelope(server, who, kind, row, payload).ok()) continue;
    Dispatch(server, who, row, payload);
  }
  (void)server.Stats();
  return 0;
}
