// paintbrush-hostile: a hostile client for the hostile eval (tests/eval/hostile_eval.cc). Runs one
// attack class of issue-style abuse against a paintbrush-server over DDS for a while, as fast as
// the attack's rate allows, without waiting for answers, and prints what came back as one JSON
// line: {"attack", "sent", "ok", "refused", "refused_by_code": {...}, "views"}.
//
// Attacks (--attack): zero_focal_view, zero_focal_frame, brush_bomb, class_flood, png_bomb,
// huge_view, rotating_ids, bad_class_names, malformed, big_frames (not hostile: frames at the
// size limit, to measure how long fusing one holds the map).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/rgbd_frame.h"
#include "common/stage_timer.h"
#include "common/transport/dds_transport.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/session.pb.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"

namespace paintbrush::hostile {
namespace {

using transport::Envelope;
using transport::MessageKind;
using Clock = std::chrono::steady_clock;

// One message of an attack: the stream it goes on and the envelope (ids, kind, payload).
struct Shot {
  MessageKind stream;
  Envelope envelope;
};

PinholeCamera Camera(int width, int height, double focal_px) {
  return {width, height, focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1)};
}

// A wall 2 m ahead of the origin, 64x48, as a client would send it.
proto::DepthFrame WallFrame(uint64_t index, const PinholeCamera& camera) {
  RgbdFrame frame;
  frame.frame_index = index;
  frame.camera = camera;
  frame.depth_m = cv::Mat(camera.height, camera.width, CV_32FC1, cv::Scalar(2.0f));
  frame.colour_bgr = cv::Mat(camera.height, camera.width, CV_8UC3, cv::Scalar(90, 120, 150));
  return FrameToProto(frame, FrameEncoding{});
}

proto::ViewRequest View(uint64_t id, const PinholeCamera& camera) {
  proto::ViewRequest request;
  request.set_request_id(id);
  *request.mutable_intrinsics() = CameraToProto(camera);
  *request.mutable_t_w_c() = PoseToProto(Eigen::Isometry3d::Identity());
  request.set_encoding(proto::IMAGE_RAW);
  return request;
}

proto::Command Stroke(uint64_t id, int points, float spacing_m, float brush_m) {
  proto::Command command;
  proto::LaserStroke* stroke = command.mutable_stroke();
  stroke->set_stroke_id(id);
  for (int i = 0; i < points; ++i) {
    for (const float v : {-0.3f + spacing_m * i, 0.0f, 2.0f}) stroke->add_points_w(v);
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

// Makes the n-th message of an attack.
using Attack = std::function<Shot(uint64_t n)>;

// The attacks, by name, with the rate they are sent at (0: as fast as writes go).
struct AttackRow {
  const char* name;
  double rate_hz;
  std::function<Attack(const std::string& client_id)> make;
};

Shot Message(MessageKind kind, const std::string& client_id, const std::string& payload) {
  Shot shot{kind, {}};
  shot.envelope.session_id = "attack-" + client_id;
  shot.envelope.client_id = client_id;
  shot.envelope.kind = static_cast<int32_t>(kind);
  shot.envelope.payload = payload;
  return shot;
}

Attack ZeroFocalView(const std::string& id) {
  return [id](uint64_t n) {
    return Message(MessageKind::kViewRequest, id,
                   View(n, Camera(640, 480, n % 2 ? 1e-6 : 1e-3)).SerializeAsString());
  };
}

Attack ZeroFocalFrame(const std::string& id) {
  return [id](uint64_t n) {
    proto::DepthFrame frame = WallFrame(n, Camera(64, 48, 1e-6));
    frame.set_want_view(n % 2 == 0);
    return Message(MessageKind::kDepthFrame, id, frame.SerializeAsString());
  };
}

// A stroke of points 10 m apart with a 2 m brush (and the limit's own 1 m), then its label.
Attack BrushBomb(const std::string& id) {
  return [id](uint64_t n) {
    const uint64_t stroke = n / 2 + 1;
    if (n % 2 == 0) {
      return Message(
          MessageKind::kCommand, id,
          Stroke(stroke, 40 + static_cast<int>(n % 7) * 200, 10.0f, stroke % 2 ? 2.0f : 1.0f)
              .SerializeAsString());
    }
    return Message(MessageKind::kCommand, id, Label(stroke, "bomb").SerializeAsString());
  };
}

// A new (empty) class per label, past the server's class limit.
Attack ClassFlood(const std::string& id) {
  return [id](uint64_t n) {
    const uint64_t stroke = n / 2 + 1;
    if (n % 2 == 0) {
      return Message(MessageKind::kCommand, id,
                     Stroke(stroke, 2, 0.05f, 0.05f).SerializeAsString());
    }
    return Message(MessageKind::kCommand, id,
                   Label(stroke, "flood" + std::to_string(stroke)).SerializeAsString());
  };
}

// A depth PNG that decodes to 8192x8192 (about 130 kB on the wire) in a 640x480 frame, and one
// whose intrinsics claim the whole 8192x8192.
Attack PngBomb(const std::string& id) {
  std::vector<uchar> png;
  cv::imencode(".png", cv::Mat(8192, 8192, CV_16UC1, cv::Scalar(0)), png,
               {cv::IMWRITE_PNG_COMPRESSION, 9});
  auto bytes = std::make_shared<std::string>(png.begin(), png.end());
  return [id, bytes](uint64_t n) {
    proto::DepthFrame frame = WallFrame(n, Camera(640, 480, 525));
    if (n % 2) *frame.mutable_intrinsics() = CameraToProto(Camera(8192, 8192, 6000));
    frame.set_depth(*bytes);
    return Message(MessageKind::kDepthFrame, id, frame.SerializeAsString());
  };
}

// 8192x8192 view requests, and a member asking for views of that size.
Attack HugeView(const std::string& id) {
  return [id](uint64_t n) {
    if (n % 10 == 9) {
      proto::Command command;
      command.mutable_view()->set_width(8192);
      command.mutable_view()->set_height(8192);
      return Message(MessageKind::kCommand, id, command.SerializeAsString());
    }
    return Message(MessageKind::kViewRequest, id,
                   View(n, Camera(8192, 8192, 6000)).SerializeAsString());
  };
}

// Valid frames at the size limit (1920x1080, 2 MPix): what one frame's fusion holds the map for.
Attack BigFrames(const std::string& id) {
  auto frame = std::make_shared<proto::DepthFrame>(WallFrame(0, Camera(1920, 1080, 1000)));
  return [id, frame](uint64_t n) {
    frame->set_frame_index(n);
    frame->mutable_t_w_c()->set_matrix_row_major(3, 0.01 * static_cast<double>(n % 100));
    return Message(MessageKind::kDepthFrame, id, frame->SerializeAsString());
  };
}

// Valid small frames, each under a client id never seen before.
Attack RotatingIds(const std::string& id) {
  auto frame = std::make_shared<std::string>(WallFrame(0, Camera(64, 48, 50)).SerializeAsString());
  return [id, frame](uint64_t n) {
    return Message(MessageKind::kDepthFrame, id + "-" + std::to_string(n), *frame);
  };
}

// Class names with NUL, terminal escapes, bidi overrides, zero-width characters, over-long.
Attack BadClassNames(const std::string& id) {
  static const std::vector<std::string> kNames = {std::string("tr\0ee", 5),
                                                  "tree\x1b[2J\x1b[H",
                                                  "tree\xe2\x80\xae"
                                                  "eert",
                                                  "tr\xe2\x80\x8b"
                                                  "ee",
                                                  std::string(300, 'a'),
                                                  "\xff\xfe",
                                                  "tree\r\nroot",
                                                  "\xef\xbb\xbftree"};
  return [id](uint64_t n) {
    const uint64_t stroke = n / 2 + 1;
    if (n % 2 == 0) {
      return Message(MessageKind::kCommand, id,
                     Stroke(stroke, 2, 0.05f, 0.05f).SerializeAsString());
    }
    return Message(MessageKind::kCommand, id,
                   Label(stroke, kNames[stroke % kNames.size()]).SerializeAsString());
  };
}

// Envelopes of the wrong kind, random bytes, NaN poses, bad ids.
Attack Malformed(const std::string& id) {
  return [id](uint64_t n) {
    Shot shot = Message(MessageKind::kDepthFrame, id, "\xff\xff\xff\xff not a protobuf");
    switch (n % 5) {
      case 0:
        break;
      case 1:
        shot.envelope.kind = 99;
        break;
      case 2: {
        proto::DepthFrame frame = WallFrame(n, Camera(64, 48, 50));
        frame.mutable_t_w_c()->set_matrix_row_major(0, std::numeric_limits<double>::quiet_NaN());
        shot.envelope.payload = frame.SerializeAsString();
        break;
      }
      case 3:
        shot.envelope.client_id = "bad\x07id";
        break;
      default:
        shot.envelope.payload.clear();
        break;
    }
    return shot;
  };
}

const std::vector<AttackRow>& Attacks() {
  static const std::vector<AttackRow> kAttacks = {
      {"zero_focal_view", 200, ZeroFocalView},
      {"zero_focal_frame", 200, ZeroFocalFrame},
      {"brush_bomb", 150, BrushBomb},
      {"class_flood", 400, ClassFlood},
      {"png_bomb", 50, PngBomb},
      {"huge_view", 200, HugeView},
      {"rotating_ids", 0, RotatingIds},
      {"bad_class_names", 150, BadClassNames},
      {"big_frames", 5, BigFrames},
      {"malformed", 500, Malformed},
  };
  return kAttacks;
}

// What came back.
struct Tally {
  uint64_t sent = 0, ok = 0, refused = 0, views = 0, write_errors = 0;
  std::map<std::string, uint64_t> by_code;
};

std::string TallyJson(const std::string& attack, const Tally& t) {
  std::string codes;
  for (const auto& [code, count] : t.by_code) {
    codes += (codes.empty() ? "\"" : ", \"") + code + "\": " + std::to_string(count);
  }
  return "{\"attack\": \"" + attack + "\", \"sent\": " + std::to_string(t.sent) +
         ", \"write_errors\": " + std::to_string(t.write_errors) +
         ", \"ok\": " + std::to_string(t.ok) + ", \"refused\": " + std::to_string(t.refused) +
         ", \"views\": " + std::to_string(t.views) + ", \"refused_by_code\": {" + codes + "}}";
}

// Takes what the server sent back: statuses to any of the attack's ids (all start with
// `client_id`), views.
void Collect(transport::EnvelopeReader& statuses, transport::EnvelopeReader& views,
             const std::string& client_id, Tally* t) {
  for (const Envelope& e : statuses.Take(1024)) {
    proto::Status status;
    if (e.client_id.rfind(client_id, 0) != 0 || !status.ParseFromString(e.payload)) continue;
    if (status.code() == proto::OK) {
      ++t->ok;
    } else {
      ++t->refused;
      ++t->by_code[proto::StatusCode_Name(status.code())];
    }
  }
  t->views += views.Take(64).size();
}

struct Streams {
  std::unique_ptr<transport::Participant> participant;
  std::map<MessageKind, std::unique_ptr<transport::EnvelopeWriter>> writers;
  std::unique_ptr<transport::EnvelopeReader> statuses, views;
};

Result<Streams> Open(int domain) {
  Streams s;
  auto participant = transport::Participant::Create(domain);
  if (!participant.ok()) return participant.status();
  s.participant = std::move(participant).value();
  for (MessageKind kind : {MessageKind::kDepthFrame, MessageKind::kViewRequest,
                           MessageKind::kCommand, MessageKind::kMembership}) {
    auto writer = transport::EnvelopeWriter::Create(*s.participant, kind);
    if (!writer.ok()) return writer.status();
    if (!(*writer)->WaitForReaders(1, 30.0)) {
      return Status(StatusCode::kUnavailable, "no server on DDS domain " + std::to_string(domain));
    }
    s.writers[kind] = std::move(writer).value();
  }
  // The answers come in each client's partition, whose writers the server creates once it
  // admits the client (transient-local: nothing to wait for here).
  const std::string answers = transport::EveryClientPartition(transport::kDefaultPartition);
  auto statuses = transport::EnvelopeReader::Create(*s.participant, MessageKind::kStatus, answers);
  auto views =
      transport::EnvelopeReader::Create(*s.participant, MessageKind::kRaycastView, answers);
  if (!statuses.ok()) return statuses.status();
  if (!views.ok()) return views.status();
  s.statuses = std::move(statuses).value();
  s.views = std::move(views).value();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // as RemoteMapService::Connect
  return s;
}

// Sends the attack for `duration_s` at its rate, then waits `drain_s` for the last answers.
Tally Run(const AttackRow& row, Streams& s, const std::string& client_id, double duration_s) {
  const Attack attack = row.make(client_id);
  Tally tally;
  const auto start = Clock::now();
  const auto end = start + std::chrono::duration<double>(duration_s);
  auto next = start;
  for (uint64_t n = 0; Clock::now() < end; ++n) {
    Shot shot = attack(n);
    shot.envelope.seq = n + 1;
    shot.envelope.stamp_ns = WallClockNs();
    const Status written = s.writers[shot.stream]->Write(shot.envelope);
    ++tally.sent;
    if (!written.ok()) ++tally.write_errors;
    if (n % 16 == 0) Collect(*s.statuses, *s.views, client_id, &tally);
    if (row.rate_hz > 0) {
      next += std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(1.0 / row.rate_hz));
      std::this_thread::sleep_until(next);
    }
  }
  // Answers still on their way.
  const auto drain_end = Clock::now() + std::chrono::seconds(2);
  while (Clock::now() < drain_end) {
    Collect(*s.statuses, *s.views, client_id, &tally);
    s.statuses->WaitForData(0.1);
  }
  return tally;
}

int Main(int argc, char** argv) {
  CommandLine cli("paintbrush-hostile",
                  "Runs one attack against paintbrush-server over DDS and prints what came back "
                  "as one JSON line.");
  cli.AddOption("domain", "DDS domain id", "0");
  cli.AddOption("attack",
                "which attack (zero_focal_view, zero_focal_frame, brush_bomb, "
                "class_flood, png_bomb, huge_view, rotating_ids, bad_class_names, "
                "malformed, big_frames)");
  cli.AddOption("duration", "seconds of attack", "10");
  cli.AddOption("client-id", "the attacker's client id (rotating_ids: its prefix)", "attacker");
  cli.AddFlag("help", "show this help");
  if (Status s = cli.Parse(argc, argv); !s.ok()) {
    std::fprintf(stderr, "paintbrush-hostile: %s\n", s.message().c_str());
    return 2;
  }
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  const AttackRow* row = nullptr;
  for (const AttackRow& r : Attacks()) {
    if (r.name == cli.Get("attack")) row = &r;
  }
  Result<int> domain = cli.GetInt("domain");
  Result<double> duration = cli.GetDouble("duration");
  if (row == nullptr || !domain.ok() || !duration.ok()) {
    std::fprintf(stderr,
                 "paintbrush-hostile: give --attack (one of the list), --domain, "
                 "--duration\n");
    return 2;
  }
  Result<Streams> streams = Open(*domain);
  if (!streams.ok()) {
    std::fprintf(stderr, "paintbrush-hostile: %s\n", streams.status().ToString().c_str());
    return 1;
  }
  const Tally tally = Run(*row, *streams, cli.Get("client-id"), *duration);
  std::printf("%s\n", TallyJson(row->name, tally).c_str());
  return 0;
}

}  // namespace
}  // namespace paintbrush::hostile

int main(int argc, char** argv) { return paintbrush::hostile::Main(argc, argv); }
