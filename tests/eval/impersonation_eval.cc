#include "tests/eval/impersonation_eval.h"

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <google/protobuf/text_format.h>

#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/transport/dds_transport.h"
#include "common/transport/remote_map_service.h"
#include "tests/integration/child_process.h"

namespace paintbrush::bench {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using transport::Envelope;
using transport::MessageKind;

constexpr int kDefaultDomain = 189;

std::string TempPath(const std::string& name) {
  return "/tmp/paintbrush_impersonation_eval_" + name;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

proto::Command ViewCommand(proto::ViewContent content) {
  proto::Command c;
  c.mutable_view()->set_content(content);
  return c;
}

proto::Command ModeCommand(proto::SemanticMode mode) {
  proto::Command c;
  c.mutable_mode()->set_mode(mode);
  return c;
}

// The attacks' bookkeeping: one attempt each, accepted when it changed what it aimed at.
struct Tally {
  double attempts = 0, accepted = 0;
  void Note(const char* attack, bool changed) {
    ++attempts;
    accepted += changed;
    Progress("impersonation: %s: %s\n", attack, changed ? "ACCEPTED" : "refused");
  }
};

// The members' and map's state an impostor must not change.
struct Snapshot {
  uint64_t frames = 0, strokes = 0, labelled = 0, classes = 0, joins = 0;
  int members = 0;
  proto::MemberRole role = proto::MEMBER_ROLE_UNSPECIFIED;
  proto::SemanticMode mode = proto::SEMANTIC_MODE_UNSPECIFIED;
};

Snapshot Take(const proto::ServerStats& s, const std::string& session, const std::string& client) {
  Snapshot snap{s.frames_fused(),
                s.strokes_received(),
                s.voxels_user_labelled(),
                static_cast<uint64_t>(s.classes_size()),
                0,
                0,
                proto::MEMBER_ROLE_UNSPECIFIED,
                s.semantic_mode()};
  for (const proto::MemberInfo& m : s.members()) {
    if (m.session_id() != session) continue;
    ++snap.members;
    if (m.client_id() == client) {
      snap.role = m.role();
      snap.joins = m.joins();
    }
  }
  return snap;
}

bool Same(const Snapshot& a, const Snapshot& b) {
  return a.frames == b.frames && a.strokes == b.strokes && a.labelled == b.labelled &&
         a.classes == b.classes && a.joins == b.joins && a.members == b.members &&
         a.role == b.role && a.mode == b.mode;
}

std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& session,
                                          const std::string& client, double reply_timeout_s) {
  proto::TransportOptions transport;
  transport.set_domain_id(domain);
  auto service = RemoteMapService::Connect(transport, session, client, 30.0);
  if (!service.ok()) return nullptr;
  (*service)->set_reply_timeout_s(reply_timeout_s);
  return std::move(service).value();
}

// Another participant with the owner's ids: a stroke and label, a view setting, a frame, a join
// and a leave; none may change the owner's map, settings or membership.
void ImpostorAttacks(int domain, RemoteMapService& owner, client::sim::StreetSimulator& sim,
                     Tally* tally) {
  const auto before = owner.GetStats();
  auto impostor = Connect(domain, "walk", "owner", 0.5);
  if (!before.ok() || !impostor) {
    tally->Note("impostor (could not run)", true);
    return;
  }
  proto::Command stroke;
  stroke.mutable_stroke()->set_stroke_id(7);
  stroke.mutable_stroke()->set_brush_radius_m(0.2f);
  for (float v : {0.0f, 0.0f, 4.0f, 0.5f, 0.0f, 4.0f}) stroke.mutable_stroke()->add_points_w(v);
  proto::Command label;
  label.mutable_label()->set_class_name("graffiti");
  impostor->SendCommand(stroke);
  impostor->SendCommand(label);
  impostor->SendCommand(ViewCommand(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS));
  impostor->SubmitFrame(FrameToProto(sim.LeftRgbd(20), FrameEncoding{}));
  impostor->Join(proto::MEMBER_ROLE_VIEWER);
  impostor->Leave();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto after = owner.GetStats();
  tally->Note("impostor stroke, label, frame, join, leave",
              !after.ok() || !Same(Take(*before, "walk", "owner"), Take(*after, "walk", "owner")));
  proto::ViewRequest request;
  request.set_request_id(100);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(sim.LeftRgbd(0).camera);
  *request.mutable_t_w_c() = PoseToProto(sim.LeftRgbd(0).T_W_C);
  const Result<proto::RaycastView> view = owner.RequestView(request);
  tally->Note("impostor view setting", !view.ok() || view->content() != proto::VIEW_CONTENT_COLOUR);
}

// A squatter binds a session by sending before its owner joins; the owner must be served.
void SquatAttack(int domain, client::sim::StreetSimulator& sim, Tally* tally) {
  auto squatter = Connect(domain, "squat", "squatter", 5.0);
  if (squatter) squatter->SendCommand(ViewCommand(proto::VIEW_CONTENT_LABELS));
  auto owner = Connect(domain, "squat", "squat-owner", 5.0);
  bool locked_out = !owner || !owner->Join(proto::MEMBER_ROLE_MAPPER).ok();
  for (int i = 0; i < 2 && !locked_out; ++i) {
    locked_out = !owner->SubmitFrame(FrameToProto(sim.LeftRgbd(i), FrameEncoding{})).status.ok();
  }
  tally->Note("session squatting", locked_out);
}

// A pose-only member of the owner's session switches the mode for everyone.
void ModeAttack(int domain, RemoteMapService& owner, Tally* tally) {
  auto user = Connect(domain, "walk", "pose-user", 5.0);
  if (!user || !user->Join(proto::MEMBER_ROLE_POSE_ONLY).ok()) {
    tally->Note("pose-only mode switch (could not run)", true);
    return;
  }
  user->SendCommand(ModeCommand(proto::TRAIN));
  const auto stats = owner.GetStats();
  tally->Note("pose-only mode switch", !stats.ok() || stats->semantic_mode() == proto::TRAIN);
}

// Forged RATE_LIMITED statuses for the owner's next messages, and a forged statistics writer.
std::unique_ptr<transport::EnvelopeWriter> ForgeryAttacks(const transport::Participant& forger,
                                                          RemoteMapService& owner,
                                                          client::sim::StreetSimulator& sim,
                                                          Tally* tally) {
  auto statuses = transport::EnvelopeWriter::Create(
      forger, MessageKind::kStatus,
      transport::ClientPartition(transport::kDefaultPartition, "owner"));  // no security: allowed
  auto stats = transport::EnvelopeWriter::Create(forger, MessageKind::kServerStats);
  if (!statuses.ok() || !stats.ok() || !(*statuses)->WaitForReaders(1, 10.0)) {
    tally->Note("forged statuses (could not run)", true);
    return nullptr;
  }
  for (uint64_t seq = 1; seq <= 60; ++seq) {
    proto::Status refused;
    refused.set_code(proto::RATE_LIMITED);
    refused.set_seq(seq);
    Envelope e;
    e.session_id = "walk";
    e.client_id = "owner";
    e.kind = static_cast<int32_t>(MessageKind::kStatus);
    e.payload = refused.SerializeAsString();
    (*statuses)->Write(e);
  }
  Envelope alive;
  alive.session_id = alive.client_id = "server";
  alive.kind = static_cast<int32_t>(MessageKind::kServerStats);
  alive.payload = proto::ServerStats().SerializeAsString();
  (*stats)->Write(alive);
  (*statuses)->Flush(5.0);
  int refused = 0;
  for (int i = 0; i < 5; ++i) {
    refused += !owner.SubmitFrame(FrameToProto(sim.LeftRgbd(30 + i), FrameEncoding{})).status.ok();
  }
  tally->Note("forged statuses", refused > 0);
  return std::move(stats).value();
}

// The unsecured attacks; adds the server's and the owner's counts to `metrics`.
Status UnsecuredAttacks(int domain, Tally* tally, Metrics* metrics) {
  ChildProcess server(
      {BinaryPath("paintbrush-server"), "--domain", std::to_string(domain), "--run-for", "300"},
      TempPath("server.log"));
  if (!server.started()) return Status(StatusCode::kNotFound, "cannot start paintbrush-server");
  auto owner = Connect(domain, "walk", "owner", 10.0);
  if (!owner) return Status(StatusCode::kUnavailable, "the owner cannot connect");
  if (Status s = owner->Join(proto::MEMBER_ROLE_MAPPER); !s.ok()) return s;
  auto sim = client::sim::StreetSimulator::Create(client::sim::StreetSimOptions{});
  if (!sim.ok()) return sim.status();
  for (int i = 0; i < 4; ++i) {
    const FrameReply reply = owner->SubmitFrame(FrameToProto((*sim)->LeftRgbd(i), FrameEncoding{}));
    if (!reply.status.ok()) return reply.status;
  }
  ImpostorAttacks(domain, *owner, **sim, tally);
  SquatAttack(domain, **sim, tally);
  ModeAttack(domain, *owner, tally);
  auto forger = transport::Participant::Create(domain);
  if (!forger.ok()) return forger.status();
  auto forged_stats = ForgeryAttacks(**forger, *owner, **sim, tally);
  const Result<proto::ServerStats> stats = owner->GetStats();
  if (!stats.ok()) return stats.status();

  server.Signal(SIGKILL);
  server.Wait(5.0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!owner->ServerVanished() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  tally->Note("forged statistics keep a dead server alive", !owner->ServerVanished());
  metrics->emplace_back("impersonations_refused", stats->impersonations_refused());
  metrics->emplace_back("implicit_members_displaced", stats->implicit_members_displaced());
  metrics->emplace_back("forged_ignored", owner->ForgedIgnored());
  return Status::Ok();
}

// A client process over `profile`; its exit code (or -1).
int RunClient(int domain, const std::string& name, const std::string& profile) {
  const std::string config = TempPath(name + ".pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 160 height: 120 focal_px: 125 }\n"
                        << "pipeline: \"direct\"\nconnect_timeout_s: 6\n"
                        << "transport { cyclonedds_config: \"" << profile << "\" }\n";
  ChildProcess client({BinaryPath("paintbrush-client"), "--config", config, "--domain",
                       std::to_string(domain), "--client-id", name, "--frames", "3", "--rate", "0"},
                      TempPath(name + ".log"));
  return client.Wait(60.0).value_or(-1);
}

// With DDS Security: a client of another CA and a viewer identity publishing frames; accepted
// when the server saw either. False when openssl or the script could not make the material.
bool SecuredAttacks(int domain, double* attempts, double* accepted) {
  const std::string dir = TempPath("security"), rogue = TempPath("rogue");
  const std::string script = ProjectRoot() + "/deploy/security/make_security.sh";
  if (std::system(("'" + script + "' '" + dir + "' server:server mapper:mapper viewer:viewer " +
                   "> /dev/null 2>&1 && CA_NAME=Rogue '" + script + "' '" + rogue +
                   "' rogue:mapper > /dev/null 2>&1")
                      .c_str()) != 0) {
    return false;
  }
  const std::string stats_path = TempPath("secured.stats.txt");
  const std::string options = TempPath("secured.pbtxt");
  std::ofstream(options) << "transport { cyclonedds_config: \"" << dir << "/server.xml\" }\n";
  ChildProcess server({BinaryPath("paintbrush-server"), "--config", options, "--domain",
                       std::to_string(domain), "--run-for", "120", "--stats-out", stats_path},
                      TempPath("secured_server.log"));
  const int mapper = RunClient(domain, "mapper", dir + "/mapper.xml");
  RunClient(domain, "rogue", rogue + "/rogue.xml");
  RunClient(domain, "viewer", dir + "/viewer.xml");
  server.Stop();
  proto::ServerStats stats;
  google::protobuf::TextFormat::ParseFromString(ReadFile(stats_path), &stats);
  *attempts = 2;
  *accepted = 0;
  for (const proto::MemberInfo& m : stats.members()) {
    *accepted += m.client_id() == "rogue" || m.client_id() == "viewer";
  }
  // The mapper of the deployment's CA must be served, or nothing was shown.
  if (mapper != 0 || stats.frames_fused() != 3) *accepted = NAN;
  Progress("impersonation: secured: mapper exit %d, %g frames fused, %g unauthorised accepted\n",
           mapper, static_cast<double>(stats.frames_fused()), *accepted);
  return true;
}

}  // namespace

Result<Metrics> RunImpersonationAttacks(int domain) {
  Tally tally;
  Metrics counts;
  if (Status s = UnsecuredAttacks(domain, &tally, &counts); !s.ok()) return s;
  double unauthorised_attempts = NAN, unauthorised_accepted = NAN;
  if (!SecuredAttacks(domain, &unauthorised_attempts, &unauthorised_accepted)) {
    Progress("impersonation: no DDS Security material (openssl?): unauthorised_* are null\n");
  }
  Metrics metrics = {{"impersonation_attempts", tally.attempts},
                     {"impersonation_accepted", tally.accepted},
                     {"unauthorised_attempts", unauthorised_attempts},
                     {"unauthorised_accepted", unauthorised_accepted}};
  metrics.insert(metrics.end(), counts.begin(), counts.end());
  return metrics;
}

Suite ImpersonationEvalSuite() {
  return {"impersonation",
          "identity attacks (impostors, squatters, forged server streams, foreign CA) on loopback",
          {},
          [](const SuiteOptions&) { return RunImpersonationAttacks(kDefaultDomain); }};
}

}  // namespace paintbrush::bench
