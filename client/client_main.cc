// paintbrush-client: the glasses. Runs the glasses pipeline (laser tracker, stereo with the laser
// prior, visual odometry, strokes) on a frame source (simulated street, recorded rig, RGB-D
// datasets), or sends a source's frames as they are ("direct"); streams frames, strokes and text
// commands to a paintbrush-server over DDS and saves the views it gets back.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "client/client_options.h"
#include "client/commands.h"
#include "client/glasses_pipeline.h"
#include "client/object_layer_subscriber.h"
#include "client/pacer.h"
#include "client/robot_client.h"
#include "client/sources/scan_source.h"
#include "client/sources/source_registry.h"
#include "client/view_strip.h"
#include "client/voice/voice_commands.h"
#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/stage_timer.h"
#include "common/transport/remote_map_service.h"

namespace {

using namespace paintbrush;

int Fail(const std::string& message, int code = 2) {
  std::fprintf(stderr, "paintbrush-client: %s\n", message.c_str());
  return code;
}

CommandLine DeclareOptions() {
  CommandLine cli("paintbrush-client",
                  "Streams depth frames with poses from a source to paintbrush-server over DDS "
                  "and saves the rendered views it gets back.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.ClientOptions)",
                ProjectRoot() + "/deploy/client.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides transport.domain_id");
  cli.AddOption("source", "source kind, overrides source.kind; one of:\n" +
                              client::sources::SourceKindsHelp(std::string(31, ' ')) +
                              "\n                               robots (--role robot):\n" +
                              client::sources::ScanSourceKindsHelp(std::string(31, ' ')));
  cli.AddOption("dataset", "dataset folder, overrides source.dataset_dir");
  cli.AddOption("frames", "frames to send, overrides source.max_frames");
  cli.AddOption("first-frame", "first frame of the source, overrides source.first_frame");
  cli.AddOption("run-for", "seconds to run, overrides run_for_s");
  cli.AddOption("rate", "frames per second, overrides rate_hz");
  cli.AddOption("view-every",
                "ask for a view after every Nth frame (0: never), overrides view_every");
  cli.AddOption("views-out", "folder for the last view PNGs, overrides view_out_dir");
  cli.AddOption("layer-out",
                "robots: folder for the final object layer (table; office PNG), overrides "
                "layer_out_dir");
  cli.AddOption("strip-out",
                "pose-only: PNG strip of the views around a re-estimation, overrides strip_out");
  cli.AddOption("client-id", "client id, overrides client_id");
  cli.AddOption("session-id", "session id, overrides session_id");
  cli.AddOption("pipeline", "glasses or direct, overrides pipeline");
  cli.AddOption("role",
                "mapper, pose-only (only poses, laser points and commands go out), viewer or "
                "robot (a scan source through the object detectors), overrides role");
  cli.AddOption("command",
                "text commands sent before streaming, separated by ';' (\"label tree\", "
                "\"train\", \"test\", \"highlight door\", \"show labels\"); adds to commands");
  cli.AddOption("voice",
                "spoken commands: WAV file, - (WAV on stdin) or alsa:DEVICE; sends what "
                "is recognised as --command would, overrides voice.recording");
  cli.AddOption("speak-out", "spoken feedback: WAV file or alsa:DEVICE, overrides voice.speak_out");
  cli.AddFlag("no-stream", "send the commands only, then exit (sets commands_only)");
  cli.AddFlag("reconnect",
              "when the server vanishes, wait for one (reconnect_timeout_s) and resume; sets "
              "reconnect");
  cli.AddFlag("label-strokes-from-truth",
              "simulations: name each finished stroke's class as the helper would");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  return cli;
}

// The built-in defaults, then the options file, then the command line; validated.
Result<proto::ClientOptions> LoadOptions(const CommandLine& cli) {
  proto::ClientOptions options = client::DefaultClientOptions();
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok()) return s;
  proto::SourceOptions* source = options.mutable_source();
  for (const Status& s :
       {cli.OverrideNumber(
            "domain",
            [&](double v) { options.mutable_transport()->set_domain_id(static_cast<int>(v)); }),
        cli.OverrideNumber("frames",
                           [&](double v) { source->set_max_frames(static_cast<int>(v)); }),
        cli.OverrideNumber("first-frame",
                           [&](double v) { source->set_first_frame(static_cast<int>(v)); }),
        cli.OverrideNumber("run-for", [&](double v) { options.set_run_for_s(v); }),
        cli.OverrideNumber("rate", [&](double v) { options.set_rate_hz(v); }),
        cli.OverrideNumber("view-every",
                           [&](double v) { options.set_view_every(static_cast<int>(v)); })}) {
    if (!s.ok()) return s;
  }
  if (cli.Has("source")) source->set_kind(cli.Get("source"));
  if (cli.Has("dataset")) source->set_dataset_dir(cli.Get("dataset"));
  if (cli.Has("views-out")) options.set_view_out_dir(cli.Get("views-out"));
  if (cli.Has("layer-out")) options.set_layer_out_dir(cli.Get("layer-out"));
  if (cli.Has("strip-out")) options.set_strip_out(cli.Get("strip-out"));
  if (cli.Has("client-id")) options.set_client_id(cli.Get("client-id"));
  if (cli.Has("session-id")) options.set_session_id(cli.Get("session-id"));
  if (cli.Has("pipeline")) options.set_pipeline(cli.Get("pipeline"));
  if (cli.Has("voice")) options.mutable_voice()->set_recording(cli.Get("voice"));
  if (cli.Has("speak-out")) options.mutable_voice()->set_speak_out(cli.Get("speak-out"));
  if (cli.Has("role")) options.set_role(cli.Get("role"));
  if (cli.Has("no-stream")) options.set_commands_only(true);
  if (cli.Has("reconnect")) options.set_reconnect(true);
  if (cli.Has("label-strokes-from-truth")) options.set_label_strokes_from_truth(true);
  if (cli.Has("command")) {
    const std::string text = cli.Get("command");
    for (size_t from = 0; from <= text.size();) {
      size_t to = text.find(';', from);
      if (to == std::string::npos) to = text.size();
      const std::string one = text.substr(from, to - from);
      if (one.find_first_not_of(" \t") != std::string::npos) options.add_commands(one);
      from = to + 1;
    }
  }
  if (Status s = client::ValidateClientOptions(options); !s.ok()) return s;
  return options;
}

// Commands are understood (or refused) before anything is sent.
Result<std::vector<proto::Command>> ParseCommands(const proto::ClientOptions& options) {
  std::vector<proto::Command> commands;
  for (const std::string& text : options.commands()) {
    Result<proto::Command> command = client::ParseTextCommand(text);
    if (!command.ok()) return command.status();
    commands.push_back(std::move(command).value());
  }
  return commands;
}

// Writes the view as <dir>/view_colour.png, view_depth.png (16-bit mm) and view_depth_vis.png,
// and the pose it was rendered at (the map's T_W_C, a pose-only member's corrected one) as
// view_pose.txt: the 3x4 matrix's 12 values, row by row.
Status SaveView(const ViewImages& images, const Eigen::Isometry3d& T_W_C, const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return {StatusCode::kInvalidArgument, "cannot create " + dir + ": " + ec.message()};
  cv::Mat depth_mm, vis;
  images.depth_m.convertTo(depth_mm, CV_16UC1, 1000.0);
  double max_depth = 0;
  cv::minMaxLoc(images.depth_m, nullptr, &max_depth);
  images.depth_m.convertTo(vis, CV_8UC1, max_depth > 0 ? 255.0 / max_depth : 0.0);
  cv::applyColorMap(vis, vis, cv::COLORMAP_TURBO);
  vis.setTo(cv::Scalar(0, 0, 0), images.depth_m <= 0);
  double pose[12];
  RigidToRowMajor(T_W_C, pose);
  std::ofstream pose_file(dir + "/view_pose.txt");
  pose_file.precision(17);
  for (const double value : pose) pose_file << value << (&value == &pose[11] ? "\n" : " ");
  const bool ok = pose_file.good() && cv::imwrite(dir + "/view_colour.png", images.shaded_bgr) &&
                  cv::imwrite(dir + "/view_depth.png", depth_mm) &&
                  cv::imwrite(dir + "/view_depth_vis.png", vis);
  return ok ? Status::Ok() : Status(StatusCode::kInternal, "cannot write PNG files in " + dir);
}

// `{"CODE":count,...}` members without the braces.
std::string CountsJson(const std::map<std::string, uint64_t>& counts) {
  std::string text;
  for (const auto& [code, count] : counts) {
    text += (text.empty() ? "" : ",") + std::string("\"") + code + "\":" + std::to_string(count);
  }
  return text;
}

// The client's side of one session: sends commands and frames (at the configured rate) and
// keeps what came back. NOT thread safe.
class Session {
 public:
  Session(const proto::ClientOptions& options, RemoteMapService* service,
          client::voice::GlassesVoice* voice)
      : options_(options),
        service_(service),
        voice_(voice),
        start_(std::chrono::steady_clock::now()),
        pacer_(options.rate_hz()) {
    encoding_.depth_png = options.depth_png();
    encoding_.colour_jpeg = options.colour_jpeg();
    // The layer's objects are for spoken cues: read only when someone hears them (a participant
    // of its own costs discovery, which many silent clients need not pay). Without the objects
    // stream the cues go without the layer's objects, as before.
    if (!options.voice().speak_out().empty()) {
      auto objects =
          client::ObjectLayerSubscriber::Create(options.transport(), service->server_writer());
      if (objects.ok()) objects_ = std::move(objects).value();
    }
  }

  // Sends one command, prints the answer and returns it; a refusal is counted by its code.
  Status SendCommand(const proto::Command& command) {
    ++commands_sent_;
    const Status answer = service_->SendCommand(command);
    std::printf("paintbrush-client: %s -> %s\n", client::DescribeCommand(command).c_str(),
                answer.ok() ? answer.message().c_str() : answer.ToString().c_str());
    std::fflush(stdout);
    if (!answer.ok()) ++command_errors_[StatusCodeName(answer.code())];
    return answer;
  }
  // The server corrected this pose-only member's alignment: the strip shows the views around the
  // newest correction.
  void NoteCorrection() { strip_.MarkCorrection(); }

  // False once run_for_s has passed or max_frames frames were sent.
  bool KeepGoing() const {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (options_.run_for_s() > 0 && elapsed >= options_.run_for_s()) return false;
    return !(options_.source().max_frames() > 0 &&
             sent_ >= static_cast<uint64_t>(options_.source().max_frames()));
  }

  const FrameEncoding& encoding() const { return encoding_; }

  // Sends one frame at the configured rate. A refused frame is counted and reported; an error
  // only when the view that came back cannot be decoded.
  Status SendFrame(proto::DepthFrame message);

  // Asks for the view from `T_W_C` at the configured rate, with the laser dot (if any) as the
  // cursor: what a pose-only member or a viewer sends instead of frames. A refusal is counted.
  Status SendPose(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                  const std::optional<Eigen::Vector3d>& laser_point_W);

  // Writes the last view to view_out_dir, when there is one and a folder is set.
  Status SaveLastView() const;
  // The summary JSON line; `pipeline_json` is empty or ", \"pipeline\": {...}".
  void PrintSummary(const std::string& pipeline_json) const;
  // 0 when every frame was acknowledged and every command accepted; 3 or 4 otherwise.
  int ExitCode() const {
    if (acked_ != sent_) return 3;
    return command_errors_.empty() ? 0 : 4;
  }

 private:
  const proto::ClientOptions& options_;
  RemoteMapService* const service_;
  client::voice::GlassesVoice* const voice_;                // the cues each view brings; not owned
  std::unique_ptr<client::ObjectLayerSubscriber> objects_;  // the server's layer, for the cues
  // The newest object layer, when one arrived, onto the voice's object board.
  void FillObjectBoard();
  FrameEncoding encoding_;
  const std::chrono::steady_clock::time_point start_;
  client::Pacer pacer_;  // frames and poses at rate_hz
  uint64_t sent_ = 0, acked_ = 0, views_ = 0, commands_sent_ = 0;
  std::map<std::string, uint64_t> frame_errors_, command_errors_;  // by status code name
  std::vector<double> round_trip_ms_;
  std::optional<ViewImages> last_view_;
  Eigen::Isometry3d last_view_T_W_C_ = Eigen::Isometry3d::Identity();  // where it was rendered
  client::ViewStrip strip_;  // a pose-only member's views around a re-estimation
  double last_hit_fraction_ = 0;
};

void Session::FillObjectBoard() {
  if (!objects_ || !objects_->Poll()) return;
  std::vector<client::voice::CueObject> cues;
  for (const proto::LayerObject& o : objects_->latest()->objects()) {
    if (o.position_w_size() == 2) {
      cues.push_back({o.id(), o.class_name(), {o.position_w(0), o.position_w(1), 0.0}});
    }
  }
  voice_->objects()->Update(std::move(cues));
}

Status Session::SendPose(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                         const std::optional<Eigen::Vector3d>& laser_point_W) {
  pacer_.Wait();
  proto::ViewRequest request;
  request.set_request_id(sent_ + 1);
  const bool resized = options_.view_width() > 0 && options_.view_height() > 0;
  *request.mutable_intrinsics() = CameraToProto(
      resized ? camera.Resized(options_.view_width(), options_.view_height()) : camera);
  *request.mutable_t_w_c() = PoseToProto(T_W_C);
  request.set_encoding(options_.view_encoding());
  if (laser_point_W) {
    for (int k = 0; k < 3; ++k) request.add_laser_points_w(static_cast<float>((*laser_point_W)[k]));
  }
  Stopwatch watch;
  Result<proto::RaycastView> view = service_->RequestView(request);
  round_trip_ms_.push_back(watch.ElapsedMs());
  ++sent_;
  if (view.status().code() == StatusCode::kUnavailable) return view.status();  // server gone
  if (!view.ok()) {
    ++frame_errors_[StatusCodeName(view.status().code())];
    std::fprintf(stderr, "paintbrush-client: view %llu refused: %s\n",
                 static_cast<unsigned long long>(request.request_id()),
                 view.status().ToString().c_str());
    return Status::Ok();
  }
  ++acked_;
  FillObjectBoard();
  if (Status s = voice_->OnView(*view); !s.ok()) return s;
  Result<ViewImages> images = DecodeViewImages(*view);
  if (!images.ok()) return Status(images.status().code(), "view: " + images.status().message());
  last_view_ = std::move(images).value();
  if (Result<Eigen::Isometry3d> at = PoseFromProto(view->t_w_c()); at.ok()) last_view_T_W_C_ = *at;
  last_hit_fraction_ = view->hit_fraction();
  strip_.AddView(last_view_->shaded_bgr);
  ++views_;
  return Status::Ok();
}

Status Session::SendFrame(proto::DepthFrame message) {
  pacer_.Wait();
  message.set_want_view(options_.view_every() > 0 && sent_ % options_.view_every() == 0);
  message.set_view_encoding(options_.view_encoding());
  Stopwatch watch;
  FrameReply reply = service_->SubmitFrame(message);
  round_trip_ms_.push_back(watch.ElapsedMs());
  ++sent_;
  if (reply.status.code() == StatusCode::kUnavailable) return reply.status;  // server gone
  if (!reply.status.ok()) {
    ++frame_errors_[StatusCodeName(reply.status.code())];
    std::fprintf(stderr, "paintbrush-client: frame %llu refused: %s\n",
                 static_cast<unsigned long long>(message.frame_index()),
                 reply.status.ToString().c_str());
    return Status::Ok();
  }
  ++acked_;
  if (reply.view) {
    FillObjectBoard();
    if (Status s = voice_->OnView(*reply.view); !s.ok()) return s;
    Result<ViewImages> images = DecodeViewImages(*reply.view);
    if (!images.ok()) return Status(images.status().code(), "view: " + images.status().message());
    last_view_ = std::move(images).value();
    if (Result<Eigen::Isometry3d> at = PoseFromProto(reply.view->t_w_c()); at.ok()) {
      last_view_T_W_C_ = *at;
    }
    last_hit_fraction_ = reply.view->hit_fraction();
    ++views_;
  }
  return Status::Ok();
}

Status Session::SaveLastView() const {
  if (!options_.strip_out().empty()) {
    const Status s = strip_.Write(options_.strip_out());
    std::printf("paintbrush-client: view strip %s\n",
                s.ok() ? ("written to " + options_.strip_out()).c_str() : s.ToString().c_str());
  }
  if (!last_view_ || options_.view_out_dir().empty()) return Status::Ok();
  if (Status s = SaveView(*last_view_, last_view_T_W_C_, options_.view_out_dir()); !s.ok()) {
    return s;
  }
  std::printf(
      "paintbrush-client: last view written to %s/view_colour.png, view_depth.png, "
      "view_depth_vis.png, view_pose.txt\n",
      options_.view_out_dir().c_str());
  return Status::Ok();
}

void Session::PrintSummary(const std::string& pipeline_json) const {
  const DurationSummary rt = Summarise(round_trip_ms_);
  std::printf(
      "{\"client\": \"%s\", \"role\": \"%s\", \"frames_sent\": %llu, \"frames_acked\": %llu, "
      "\"views\": %llu, "
      "\"last_view_hit_fraction\": %.4f, \"round_trip_ms_median\": %.2f, "
      "\"round_trip_ms_p95\": %.2f, \"errors\": {%s}, \"commands_sent\": %llu, "
      "\"command_errors\": {%s}%s}\n",
      options_.client_id().c_str(), options_.role().c_str(), static_cast<unsigned long long>(sent_),
      static_cast<unsigned long long>(acked_), static_cast<unsigned long long>(views_),
      last_hit_fraction_, rt.median_ms, rt.p95_ms, CountsJson(frame_errors_).c_str(),
      static_cast<unsigned long long>(commands_sent_), CountsJson(command_errors_).c_str(),
      pipeline_json.c_str());
}

// The "direct" pipeline: every frame's colour, depth and true pose as they are.
Status StreamDirect(client::sources::FrameSource& source, Session& session) {
  while (source.HasNext() && session.KeepGoing()) {
    Result<client::sources::Frame> frame = source.Next();
    if (!frame.ok()) return Status(frame.status().code(), "source: " + frame.status().ToString());
    Result<RgbdFrame> rgbd = client::sources::ToRgbdFrame(*frame);
    if (!rgbd.ok()) return Status(rgbd.status().code(), "source: " + rgbd.status().ToString());
    if (Status s = session.SendFrame(FrameToProto(*rgbd, session.encoding())); !s.ok()) return s;
  }
  return Status::Ok();
}

// Sends the finished strokes; with label_strokes_from_truth, each followed by "label <class>"
// naming the class the beam hit most often since the previous stroke ended.
class StrokeSender {
 public:
  StrokeSender(const proto::ClientOptions& options, Session* session)
      : options_(options), session_(session) {}

  // What the beam hit in this frame, when the pipeline placed a laser point.
  void Vote(const client::sources::Frame& frame, const client::GlassesOutput& out) {
    if (out.laser.has_point && !frame.truth_laser_class.empty()) {
      ++class_votes_[frame.truth_laser_class];
    }
  }

  void Send(const std::vector<client::laser::PointerStroke>& strokes, client::GlassesStats* stats) {
    for (const client::laser::PointerStroke& stroke : strokes) {
      const uint64_t id = next_stroke_id_++;
      session_->SendCommand(client::StrokeCommand(stroke, id, options_.brush_radius_m()));
      ++stats->strokes;
      if (options_.label_strokes_from_truth() && !class_votes_.empty()) {
        const auto best =
            std::max_element(class_votes_.begin(), class_votes_.end(),
                             [](const auto& a, const auto& b) { return a.second < b.second; });
        proto::Command label;
        label.mutable_label()->set_stroke_id(id);
        label.mutable_label()->set_class_name(best->first);
        session_->SendCommand(label);
      }
      class_votes_.clear();
    }
  }

 private:
  const proto::ClientOptions& options_;
  Session* const session_;
  std::map<std::string, int> class_votes_;  // what the beam hit since the last stroke ended
  uint64_t next_stroke_id_ = 1;
};

// The "glasses" pipeline on every frame: sends the frames whose pose VO found, with their laser
// point, and the strokes. Returns the pipeline's JSON member for the summary.
Result<std::string> StreamThroughGlasses(client::sources::FrameSource& source,
                                         client::GlassesPipeline& pipeline,
                                         const proto::ClientOptions& options, Session& session) {
  client::GlassesStats stats;
  StrokeSender strokes(options, &session);
  while (source.HasNext() && session.KeepGoing()) {
    Result<client::sources::Frame> frame = source.Next();
    if (!frame.ok()) return Status(frame.status().code(), "source: " + frame.status().ToString());
    Result<client::GlassesOutput> out = pipeline.Process(*frame);
    if (!out.ok()) return Status(out.status().code(), "pipeline: " + out.status().ToString());
    stats.Add(*frame, *out);
    strokes.Vote(*frame, *out);
    if (!out->vo.lost) {
      proto::DepthFrame message = FrameToProto(out->frame, session.encoding());
      if (out->laser.has_point) {
        for (int k = 0; k < 3; ++k)
          message.add_laser_points_w(static_cast<float>(out->laser.point_W[k]));
      }
      if (Status s = session.SendFrame(std::move(message)); !s.ok()) return s;
    }
    strokes.Send(out->finished_strokes, &stats);
  }
  strokes.Send(pipeline.Flush(), &stats);
  return ", " + stats.Json();
}

// When a pose-only glasses client sends a keyframe for its relative pose: at its first tracked
// frame, every keyframe_every frames, and when tracking quality drops (at most once per 30); each
// followed 5 frames later by a second one that the server checks the first against.
class KeyframeSchedule {
 public:
  explicit KeyframeSchedule(const proto::ClientOptions& options) : options_(options) {}
  // The reason to send one now ("join", "periodic", "tracking", "confirm"), or empty.
  std::string Due(uint64_t frame, double quality) {
    std::string reason;
    if (!sent_any_) {
      reason = "join";
    } else if (!confirmed_ && frame - last_ >= kConfirmAfter) {
      confirmed_ = true;
      sent_any_ = true;
      return "confirm";  // the schedule counts from the first of the pair
    } else if (frame - last_ >= static_cast<uint64_t>(options_.keyframe_every())) {
      reason = "periodic";
    } else if (quality < options_.keyframe_min_quality() && frame - last_ >= 30) {
      reason = "tracking";
    }
    if (!reason.empty()) {
      sent_any_ = true;
      confirmed_ = false;
      last_ = frame;
    }
    return reason;
  }

 private:
  static constexpr uint64_t kConfirmAfter = 5;
  const proto::ClientOptions& options_;
  bool sent_any_ = false, confirmed_ = true;
  uint64_t last_ = 0;  // frame of the last keyframe sent
};

// A pose-only member or a viewer: the pipeline (glasses: stereo for its own VO, the laser for
// pointing; direct: the source's true pose) runs here, and only the pose, with the laser dot of a
// pose-only member, goes out as a view request per frame. Returns the pipeline's JSON member.
Result<std::string> StreamPoses(client::sources::FrameSource& source,
                                client::GlassesPipeline* pipeline,
                                const proto::ClientOptions& options, Session& session) {
  const bool pointing = options.role() == "pose-only";
  client::GlassesStats stats;
  KeyframeSchedule keyframes(options);
  for (uint64_t index = 0; source.HasNext() && session.KeepGoing(); ++index) {
    Result<client::sources::Frame> frame = source.Next();
    if (!frame.ok()) return Status(frame.status().code(), "source: " + frame.status().ToString());
    if (pipeline == nullptr && !frame->T_W_C_truth) {
      return Status(StatusCode::kInvalidArgument,
                    "source: the direct pipeline needs the source's true poses");
    }
    Eigen::Isometry3d T_W_C = frame->T_W_C_truth.value_or(Eigen::Isometry3d::Identity());
    std::optional<Eigen::Vector3d> laser;
    if (pipeline != nullptr) {
      Result<client::GlassesOutput> out = pipeline->Process(*frame);
      if (!out.ok()) return Status(out.status().code(), "pipeline: " + out.status().ToString());
      stats.Add(*frame, *out);
      if (out->vo.lost) continue;
      T_W_C = out->frame.T_W_C;
      if (const std::string why = pointing ? keyframes.Due(index, out->vo.quality) : "";
          !why.empty()) {
        const Status answer = session.SendCommand(client::KeyframeCommand(out->frame, index, why));
        if (answer.ok() && answer.message().find("alignment corrected") != std::string::npos) {
          session.NoteCorrection();
        }
      }
      if (pointing && out->laser.has_point) laser = out->laser.point_W;
    }
    if (Status s = session.SendPose(source.camera(), T_W_C, laser); !s.ok()) return s;
  }
  return pipeline != nullptr ? ", " + stats.Json() : std::string();
}

// Source and pipeline, then the streaming loop of the client's role. Returns the pipeline's JSON
// member for the summary.
Result<std::string> Stream(const proto::ClientOptions& options, Session& session) {
  const bool glasses = options.pipeline() == "glasses";
  auto source = client::sources::CreateFrameSource(options.source(), /*stereo_pairs=*/glasses);
  if (!source.ok()) return Status(source.status().code(), "source: " + source.status().ToString());
  std::unique_ptr<client::GlassesPipeline> pipeline;
  if (glasses) {
    auto created = client::GlassesPipeline::Create((*source)->camera(), (*source)->baseline_m());
    if (!created.ok()) {
      return Status(created.status().code(), "pipeline: " + created.status().ToString());
    }
    pipeline = std::move(created).value();
  }
  std::printf("paintbrush-client %s (%s): %s on %s\n", options.client_id().c_str(),
              options.role().c_str(), glasses ? "glasses pipeline" : "streaming",
              (*source)->Describe().c_str());
  std::fflush(stdout);
  if (options.role() != "mapper") return StreamPoses(**source, pipeline.get(), options, session);
  if (glasses) return StreamThroughGlasses(**source, *pipeline, options, session);
  if (Status s = StreamDirect(**source, session); !s.ok()) return s;
  return std::string();
}

}  // namespace

int main(int argc, char** argv) {
  // Options: built-in defaults, the options file, the command line.
  CommandLine cli = DeclareOptions();
  if (Status s = cli.Parse(argc, argv); !s.ok()) return Fail(s.message());
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  Result<proto::ClientOptions> loaded = LoadOptions(cli);
  if (!loaded.ok()) return Fail(loaded.status().message());
  const proto::ClientOptions& options = *loaded;
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(options).c_str());
    return 0;
  }
  auto voice = client::voice::GlassesVoice::Create(options.voice());
  if (!voice.ok()) return Fail(voice.status().ToString(), 1);
  if (Status s = (*voice)->AddSpokenCommands(&*loaded); !s.ok()) return Fail(s.ToString(), 1);
  Result<std::vector<proto::Command>> commands = ParseCommands(options);
  if (!commands.ok()) return Fail(commands.status().message());

  // Connection, then the commands.
  auto service = RemoteMapService::Connect(options.transport(), options.session_id(),
                                           options.client_id(), options.connect_timeout_s());
  if (!service.ok()) return Fail(service.status().ToString(), 1);
  if (options.reconnect()) {
    (*service)->set_resume(options.reconnect_timeout_s(), [](const std::string& notice) {
      std::printf("paintbrush-client: %s\n", notice.c_str());
      std::fflush(stdout);
    });
  }
  // Membership (the role), then the commands.
  (*service)->set_session_token(options.session_token());
  const Status joined = (*service)->Join(paintbrush::RoleFromName(options.role()).value());
  if (!joined.ok()) return Fail("join: " + joined.ToString(), 1);
  std::printf("paintbrush-client %s: %s\n", options.client_id().c_str(), joined.message().c_str());
  if (options.role() == "robot") {  // scans, detections, then the commands (client/robot_client.h)
    Result<client::RobotSummary> robot = client::RunRobot(options, *commands, service->get());
    if (!robot.ok()) return Fail(robot.status().ToString(), 1);
    std::printf("%s\n", client::RobotSummaryJson(options, *robot).c_str());
    if (Status s = (*service)->Leave(); !s.ok()) return Fail("leave: " + s.ToString(), 1);
    return robot->acked != robot->scans ? 3 : (robot->errors.empty() ? 0 : 4);
  }
  Session session(options, service->get(), voice->get());
  for (const proto::Command& command : *commands) session.SendCommand(command);
  if (options.commands_only()) {
    if (Status s = (*voice)->Finish(); !s.ok()) return Fail(s.ToString(), 1);
    if (Status s = (*service)->Leave(); !s.ok()) return Fail("leave: " + s.ToString(), 1);
    return session.ExitCode();
  }

  // The streaming loop of the role, the last view, the summary; a clean end leaves the session.
  Result<std::string> pipeline_json = Stream(options, session);
  if (!pipeline_json.ok()) return Fail(pipeline_json.status().message(), 1);
  if (Status s = session.SaveLastView(); !s.ok()) return Fail(s.message(), 1);
  session.PrintSummary(*pipeline_json);
  if (Status s = (*voice)->Finish(); !s.ok()) return Fail(s.ToString(), 1);
  if (Status s = (*service)->Leave(); !s.ok()) return Fail("leave: " + s.ToString(), 1);
  return session.ExitCode();
}
