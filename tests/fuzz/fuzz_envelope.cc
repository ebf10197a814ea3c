// libFuzzer target: the bytes of one envelope as they arrive in a DDS sample (XCDR1, little
// endian), checked and read by Cyclone DDS's own deserializer for the envelope type, then taken
// as the server's edge takes an envelope: ids checked (MapServer::CheckIds, which also admits new
// client ids at a bounded rate), the kind's stream found, the payload parsed as its message.
// Nothing may crash or read out of bounds.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_cdrstream.h>

#include "common/transport/streams.h"
#include "envelope.h"  // idlc output for common/transport/envelope.idl
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/session.pb.h"
#include "proto/view.pb.h"
#include "server/map_server.h"

namespace {

using paintbrush::transport::MessageKind;

// Parses the payload as its kind's message, as the server's handlers do.
bool ParsePayload(int32_t kind, const std::string& payload) {
  switch (static_cast<MessageKind>(kind)) {
    case MessageKind::kDepthFrame:
      return paintbrush::proto::DepthFrame().ParseFromString(payload);
    case MessageKind::kViewRequest:
      return paintbrush::proto::ViewRequest().ParseFromString(payload);
    case MessageKind::kCommand:
      return paintbrush::proto::Command().ParseFromString(payload);
    case MessageKind::kMembership:
      return paintbrush::proto::Membership().ParseFromString(payload);
    default:
      return false;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size > (1u << 20)) return 0;
  // Cyclone normalises (checks bounds, terminators and lengths, swaps bytes) in place.
  // (At least one byte, so that an empty input still hands Cyclone a valid buffer.)
  std::vector<char> bytes(std::max<size_t>(size, 1));
  std::copy(data, data + size, bytes.begin());
  uint32_t offset = 0;
  const uint32_t* ops = paintbrush_wire_Envelope_desc.m_ops;
  if (dds_stream_normalize_data(bytes.data(), &offset, static_cast<uint32_t>(size), false,
                                CDR_ENC_VERSION_1, ops) == nullptr) {
    return 0;
  }
  dds_istream_t in;
  dds_istream_init(&in, offset, bytes.data(), CDR_ENC_VERSION_1);
  paintbrush_wire_Envelope sample{};
  dds_stream_read(&in, reinterpret_cast<char*>(&sample), ops);
  dds_istream_fini(&in);

  // What EnvelopeReader::Take makes of the sample, then the edge's checks.
  const std::string session_id = sample.session_id != nullptr ? sample.session_id : "";
  const std::string client_id = sample.client_id != nullptr ? sample.client_id : "";
  std::string payload;
  if (sample.payload._buffer != nullptr) {
    payload.assign(reinterpret_cast<const char*>(sample.payload._buffer), sample.payload._length);
  }
  const int32_t kind = sample.kind;
  dds_stream_free_sample(&sample, ops);
  static paintbrush::server::MapServer server(paintbrush::server::DefaultServerOptions());
  if (!server.CheckIds({session_id, client_id}).ok()) return 0;
  if (!paintbrush::transport::IsKnownKind(kind) ||
      paintbrush::transport::StreamOf(static_cast<MessageKind>(kind)).audience !=
          paintbrush::transport::Audience::kServer) {
    return 0;
  }
  (void)ParsePayload(kind, payload);
  return 0;
}
