// Writes seed corpora for the fuzz targets from real messages, as the client builds them:
//   fuzz_seed_corpus OUT_DIR
// OUT_DIR/fuzz_server/: sequences of envelopes (joins, frames with and without views, strokes,
// labels, view requests, modes, and the attacks of the cost model: a focal length near zero, a
// brush bomb, a hostile class name); OUT_DIR/fuzz_envelope/: envelopes serialized by Cyclone DDS;
// OUT_DIR/fuzz_manifest/: dataset manifests. tests/fuzz/corpus/ holds the output.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <dds/dds.h>
#include <dds/ddsi/ddsi_cdrstream.h>

#include "common/frame_codec.h"
#include "common/options.h"
#include "common/rgbd_frame.h"
#include "common/transport/streams.h"
#include "envelope.h"  // idlc output for common/transport/envelope.idl
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/session.pb.h"
#include "proto/sim_dataset.pb.h"
#include "proto/view.pb.h"

namespace {

using namespace paintbrush;
using transport::MessageKind;

// The fuzz_server input format: [selector][length, 2 bytes LE][payload]; selector bits 0-1 the
// stream (0 frames, 1 view requests, 2 commands, 3 members), bits 2-4 the ids.
enum Stream : uint8_t { kFrames = 0, kViewRequests = 1, kCommands = 2, kMembers = 3 };
std::string Record(Stream stream, const std::string& payload, int ids = 0) {
  std::string record(1, static_cast<char>(stream | (ids << 2)));
  record += static_cast<char>(payload.size() & 0xff);
  record += static_cast<char>((payload.size() >> 8) & 0xff);
  return record + payload;
}

PinholeCamera SmallCamera(double focal_px = 14) { return {16, 12, focal_px, focal_px, 7.5, 5.5}; }

// A wall 2 m ahead, grey.
proto::DepthFrame Frame(uint64_t index, bool want_view, bool compressed = true) {
  RgbdFrame frame;
  frame.frame_index = index;
  frame.camera = SmallCamera();
  frame.T_W_C.translation() = Eigen::Vector3d(0.05 * index, 0, 0);
  frame.depth_m = cv::Mat(12, 16, CV_32FC1, cv::Scalar(2.0f));
  frame.colour_bgr = cv::Mat(12, 16, CV_8UC3, cv::Scalar(90, 120, 150));
  FrameEncoding encoding;
  encoding.depth_png = compressed;
  encoding.colour_jpeg = compressed;
  proto::DepthFrame message = FrameToProto(frame, encoding);
  message.set_want_view(want_view);
  return message;
}

proto::ViewRequest View(uint64_t id, double focal_px = 14) {
  proto::ViewRequest request;
  request.set_request_id(id);
  *request.mutable_intrinsics() = CameraToProto(SmallCamera(focal_px));
  *request.mutable_t_w_c() = PoseToProto(Eigen::Isometry3d::Identity());
  request.set_encoding(proto::IMAGE_PNG);
  return request;
}

proto::Command Stroke(uint64_t id, int points, float spacing_m, float brush_m) {
  proto::Command command;
  proto::LaserStroke* stroke = command.mutable_stroke();
  stroke->set_stroke_id(id);
  for (int i = 0; i < points; ++i) {
    stroke->add_points_w(-0.2f + spacing_m * i);
    stroke->add_points_w(0.0f);
    stroke->add_points_w(2.0f);
  }
  stroke->set_brush_radius_m(brush_m);
  stroke->set_gesture("stroke");
  return command;
}

proto::Command Label(uint64_t stroke_id, const std::string& name) {
  proto::Command command;
  command.mutable_label()->set_stroke_id(stroke_id);
  command.mutable_label()->set_class_name(name);
  return command;
}

proto::Command Mode(proto::SemanticMode mode) {
  proto::Command command;
  command.mutable_mode()->set_mode(mode);
  return command;
}

std::string Join(bool leave = false) {
  proto::Membership membership;
  if (leave) {
    membership.set_leave(true);
  } else {
    membership.set_role(proto::MEMBER_ROLE_MAPPER);
  }
  return membership.SerializeAsString();
}

// The sequences fuzz_server starts from, by file name.
std::vector<std::pair<std::string, std::string>> ServerSeeds() {
  const auto s = [](const auto& message) { return message.SerializeAsString(); };
  proto::DepthFrame tiny_fov = Frame(0, true);
  *tiny_fov.mutable_intrinsics() = CameraToProto(SmallCamera(1e-6));
  proto::Command view_labels;
  view_labels.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
  return {
      {"join_frame_view", Record(kMembers, Join()) + Record(kFrames, s(Frame(0, true))) +
                              Record(kViewRequests, s(View(1)))},
      {"raw_frames",
       Record(kFrames, s(Frame(0, false, false))) + Record(kFrames, s(Frame(1, true, false)))},
      {"stroke_label", Record(kMembers, Join()) + Record(kFrames, s(Frame(0, false))) +
                           Record(kCommands, s(Stroke(1, 5, 0.1f, 0.1f))) +
                           Record(kCommands, s(Label(1, "tree"))) +
                           Record(kCommands, s(view_labels)) + Record(kViewRequests, s(View(2)))},
      {"train_test",
       Record(kFrames, s(Frame(0, false))) + Record(kCommands, s(Stroke(1, 4, 0.1f, 0.1f))) +
           Record(kCommands, s(Label(0, "road"))) + Record(kCommands, s(Mode(proto::TRAIN))) +
           Record(kCommands, s(Mode(proto::TEST))) + Record(kFrames, s(Frame(1, true)))},
      {"zero_focal_length", Record(kFrames, s(tiny_fov)) + Record(kViewRequests, s(View(1, 1e-6)))},
      {"brush_bomb", Record(kFrames, s(Frame(0, false))) +
                         Record(kCommands, s(Stroke(1, 40, 10.0f, 2.0f))) +
                         Record(kCommands, s(Label(1, "bomb")))},
      {"bad_class_name", Record(kFrames, s(Frame(0, false))) +
                             Record(kCommands, s(Stroke(1, 3, 0.1f, 0.1f))) +
                             Record(kCommands, s(Label(1, "tr\x1b[2Jee\xe2\x80\xae")))},
      {"two_clients_leave", Record(kMembers, Join(), 1) + Record(kFrames, s(Frame(0, false)), 2) +
                                Record(kFrames, s(Frame(1, false)), 1) +
                                Record(kMembers, Join(true), 1)},
  };
}

// An envelope as Cyclone DDS puts it on the wire (XCDR1, this machine's byte order).
std::string SerializedEnvelope(MessageKind kind, const std::string& payload) {
  paintbrush_wire_Envelope sample{};
  sample.session_id = const_cast<char*>("session-1");
  sample.client_id = const_cast<char*>("glasses-1");
  sample.seq = 7;
  sample.stamp_ns = 1700000000000000000;
  sample.kind = static_cast<int32_t>(kind);
  sample.payload._length = static_cast<uint32_t>(payload.size());
  sample.payload._maximum = sample.payload._length;
  sample.payload._buffer = reinterpret_cast<uint8_t*>(const_cast<char*>(payload.data()));
  dds_ostream_t out;
  dds_ostream_init(&out, 0, CDR_ENC_VERSION_1);
  dds_stream_write(&out, reinterpret_cast<const char*>(&sample),
                   paintbrush_wire_Envelope_desc.m_ops);
  std::string bytes(reinterpret_cast<const char*>(out.m_buffer), out.m_index);
  dds_ostream_fini(&out);
  return bytes;
}

std::vector<std::pair<std::string, std::string>> EnvelopeSeeds() {
  return {
      {"frame", SerializedEnvelope(MessageKind::kDepthFrame, Frame(0, true).SerializeAsString())},
      {"view_request", SerializedEnvelope(MessageKind::kViewRequest, View(1).SerializeAsString())},
      {"label", SerializedEnvelope(MessageKind::kCommand, Label(1, "tree").SerializeAsString())},
      {"join", SerializedEnvelope(MessageKind::kMembership, Join())},
  };
}

std::vector<std::pair<std::string, std::string>> ManifestSeeds() {
  proto::SimDatasetManifest frames;
  frames.set_world("street");
  frames.set_seed(1);
  *frames.mutable_camera() = CameraToProto(SmallCamera());
  frames.set_baseline_m(0.12);
  frames.set_rate_hz(15);
  frames.set_depth_scale_m(0.001);
  proto::SimFrameRecord* record = frames.add_frames();
  record->set_index(0);
  *record->mutable_t_w_c() = PoseToProto(Eigen::Isometry3d::Identity());
  proto::SimLidarManifest scans;
  scans.set_world("office");
  scans.set_azimuth_step_deg(0.2);
  scans.set_rate_hz(10);
  scans.set_max_range_m(100);
  scans.set_mount_height_m(1.2);
  proto::SimLidarScanRecord* scan = scans.add_scans();
  scan->set_points("scans/000000.ply");
  scan->set_point_count(28800);
  *scan->mutable_t_w_s() = PoseToProto(Eigen::Isometry3d::Identity());
  return {{"sim_dataset", OptionsToText(frames)}, {"lidar_dataset", OptionsToText(scans)}};
}

bool WriteAll(const std::string& dir,
              const std::vector<std::pair<std::string, std::string>>& seeds) {
  std::filesystem::create_directories(dir);
  for (const auto& [name, bytes] : seeds) {
    std::ofstream out(dir + "/" + name, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_seed_corpus OUT_DIR\n");
    return 2;
  }
  const std::string out = argv[1];
  if (!WriteAll(out + "/fuzz_server", ServerSeeds()) ||
      !WriteAll(out + "/fuzz_envelope", EnvelopeSeeds()) ||
      !WriteAll(out + "/fuzz_manifest", ManifestSeeds())) {
    std::fprintf(stderr, "fuzz_seed_corpus: cannot write under %s\n", out.c_str());
    return 1;
  }
  return 0;
}
