// paintbrush-client: the glasses. Runs the glasses pipeline (laser tracker,
// stereo with the laser prior, visual odometry, strokes) on a frame source
// (simulated street, recorded rig, RGB-D datasets), or sends a source's frames
// as they are ("direct"); streams frames, strokes and text commands to a
// paintbrush-server over DDS and saves the views it gets back.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "client/client_options.h"
#include "client/commands.h"
#include "client/glasses_pipeline.h"
#include "client/sources/source_registry.h"
#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/stage_timer.h"
#include "common/transport/remote_map_service.h"

namespace {

using namespace paintbrush;

int Fail(const std::string &message, int code = 2) {
  std::fprintf(stderr, "paintbrush-client: %s\n", message.c_str());
  return code;
}

// Writes the view as <dir>/view_colour.png, view_depth.png (16-bit mm) and
// view_depth_vis.png.
Status SaveView(const ViewImages &images, const std::string &dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec)
    return {StatusCode::kInvalidArgument,
            "cannot create " + dir + ": " + ec.message()};
  cv::Mat depth_mm, vis;
  images.depth_m.convertTo(depth_mm, CV_16UC1, 1000.0);
  double max_depth = 0;
  cv::minMaxLoc(images.depth_m, nullptr, &max_depth);
  images.depth_m.convertTo(vis, CV_8UC1,
                           max_depth > 0 ? 255.0 / max_depth : 0.0);
  cv::applyColorMap(vis, vis, cv::COLORMAP_TURBO);
  vis.setTo(cv::Scalar(0, 0, 0), images.depth_m <= 0);
  const bool ok = cv::imwrite(dir + "/view_colour.png", images.shaded_bgr) &&
                  cv::imwrite(dir + "/view_depth.png", depth_mm) &&
                  cv::imwrite(dir + "/view_depth_vis.png", vis);
  return ok ? Status::Ok()
            : Status(StatusCode::kInternal, "cannot write PNG files in " + dir);
}

} // namespace

int main(int argc, char **argv) {
  CommandLine cli("paintbrush-client",
                  "Streams depth frames with poses from a source to "
                  "paintbrush-server over DDS "
                  "and saves the rendered views it gets back.");
  cli.AddOption("config",
                "options file (proto text, paintbrush.proto.ClientOptions)",
                ProjectRoot() + "/deploy/client.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides transport.domain_id");
  cli.AddOption("source",
                "source kind, overrides source.kind; one of:\n" +
                    client::sources::SourceKindsHelp(std::string(31, ' ')));
  cli.AddOption("dataset", "dataset folder, overrides source.dataset_dir");
  cli.AddOption("frames", "frames to send, overrides source.max_frames");
  cli.AddOption("first-frame",
                "first frame of the source, overrides source.first_frame");
  cli.AddOption("run-for", "seconds to run, overrides run_for_s");
  cli.AddOption("rate", "frames per second, overrides rate_hz");
  cli.AddOption(
      "view-every",
      "ask for a view after every Nth frame (0: never), overrides view_every");
  cli.AddOption("views-out",
                "folder for the last view PNGs, overrides view_out_dir");
  cli.AddOption("client-id", "client id, overrides client_id");
  cli.AddOption("session-id", "session id, overrides session_id");
  cli.AddOption("pipeline", "glasses or direct, overrides pipeline");
  cli.AddOption(
      "command",
      "text commands sent before streaming, separated by ';' (\"label tree\", "
      "\"train\", \"test\", \"highlight door\", \"show labels\"); adds to "
      "commands");
  cli.AddFlag("no-stream",
              "send the commands only, then exit (sets commands_only)");
  cli.AddFlag(
      "label-strokes-from-truth",
      "simulations: name each finished stroke's class as the helper would");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  if (Status s = cli.Parse(argc, argv); !s.ok())
    return Fail(s.message());
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  proto::ClientOptions options = client::DefaultClientOptions();
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok())
    return Fail(s.message());
  for (const Status &s :
       {cli.OverrideNumber("domain",
                           [&](double v) {
                             options.mutable_transport()->set_domain_id(
                                 static_cast<int>(v));
                           }),
        cli.OverrideNumber("frames",
                           [&](double v) {
                             options.mutable_source()->set_max_frames(
                                 static_cast<int>(v));
                           }),
        cli.OverrideNumber("first-frame",
                           [&](double v) {
                             options.mutable_source()->set_first_frame(
                                 static_cast<int>(v));
                           }),
        cli.OverrideNumber("run-for",
                           [&](double v) { options.set_run_for_s(v); }),
        cli.OverrideNumber("rate", [&](double v) { options.set_rate_hz(v); }),
        cli.OverrideNumber("view-every", [&](double v) {
          options.set_view_every(static_cast<int>(v));
        })}) {
    if (!s.ok())
      return Fail(s.message());
  }
  if (cli.Has("source"))
    options.mutable_source()->set_kind(cli.Get("source"));
  if (cli.Has("dataset"))
    options.mutable_source()->set_dataset_dir(cli.Get("dataset"));
  if (cli.Has("views-out"))
    options.set_view_out_dir(cli.Get("views-out"));
  if (cli.Has("client-id"))
    options.set_client_id(cli.Get("client-id"));
  if (cli.Has("session-id"))
    options.set_session_id(cli.Get("session-id"));
  if (cli.Has("pipeline"))
    options.set_pipeline(cli.Get("pipeline"));
  if (cli.Has("no-stream"))
    options.set_commands_only(true);
  if (cli.Has("label-strokes-from-truth"))
    options.set_label_strokes_from_truth(true);
  if (cli.Has("command")) {
    std::string text = cli.Get("command");
    for (size_t from = 0; from <= text.size();) {
      size_t to = text.find(';', from);
      if (to == std::string::npos)
        to = text.size();
      const std::string one = text.substr(from, to - from);
      if (one.find_first_not_of(" \t") != std::string::npos)
        options.add_commands(one);
      from = to + 1;
    }
  }
  if (Status s = client::ValidateClientOptions(options); !s.ok())
    return Fail(s.message());
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(options).c_str());
    return 0;
  }

  // Commands are understood (or refused) before anything is sent.
  std::vector<proto::Command> commands;
  for (const std::string &text : options.commands()) {
    Result<proto::Command> command = client::ParseTextCommand(text);
    if (!command.ok())
      return Fail(command.status().message());
    commands.push_back(std::move(command).value());
  }
  auto service = RemoteMapService::Connect(
      options.transport(), options.session_id(), options.client_id(),
      options.connect_timeout_s());
  if (!service.ok())
    return Fail(service.status().ToString(), 1);

  uint64_t commands_sent = 0;
  std::map<std::string, uint64_t> command_errors;
  const auto send_command = [&](const proto::Command &command) {
    ++commands_sent;
    const Status answer = (*service)->SendCommand(command);
    std::printf("paintbrush-client: %s -> %s\n",
                client::DescribeCommand(command).c_str(),
                answer.ok() ? answer.message().c_str()
                            : answer.ToString().c_str());
    std::fflush(stdout);
    if (!answer.ok())
      ++command_errors[StatusCodeName(answer.code())];
  };
  for (const proto::Command &command : commands)
    send_command(command);
  if (options.commands_only()) {
    return command_errors.empty() ? 0 : 4;
  }

  FrameEncoding encoding;
  encoding.depth_png = options.depth_png();
  encoding.colour_jpeg = options.colour_jpeg();
  const auto start = std::chrono::steady_clock::now();
  const auto period =
      options.rate_hz() > 0
          ? std::chrono::duration<double>(1.0 / options.rate_hz())
          : std::chrono::duration<double>(0);
  auto next_send = start;
  uint64_t sent = 0, acked = 0, views = 0;
  std::map<std::string, uint64_t> errors;
  std::vector<double> round_trip_ms;
  std::optional<ViewImages> last_view;
  double last_hit_fraction = 0;
  const auto keep_going = [&] {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    if (options.run_for_s() > 0 && elapsed >= options.run_for_s())
      return false;
    return !(options.source().max_frames() > 0 &&
             sent >= static_cast<uint64_t>(options.source().max_frames()));
  };
  // Sends one frame at the configured rate; false when the view could not be
  // decoded.
  const auto send_frame = [&](proto::DepthFrame message) -> Status {
    std::this_thread::sleep_until(next_send);
    next_send +=
        std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    message.set_want_view(options.view_every() > 0 &&
                          sent % options.view_every() == 0);
    message.set_view_encoding(options.view_encoding());
    Stopwatch watch;
    FrameReply reply = (*service)->SubmitFrame(message);
    round_trip_ms.push_back(watch.ElapsedMs());
    ++sent;
    if (!reply.status.ok()) {
      ++errors[StatusCodeName(reply.status.code())];
      std::fprintf(stderr, "paintbrush-client: frame %llu refused: %s\n",
                   static_cast<unsigned long long>(message.frame_index()),
                   reply.status.ToString().c_str());
      return Status::Ok();
    }
    ++acked;
    if (reply.view) {
      Result<ViewImages> images = DecodeViewImages(*reply.view);
      if (!images.ok())
        return Status(images.status().code(),
                      "view: " + images.status().message());
      last_view = std::move(images).value();
      last_hit_fraction = reply.view->hit_fraction();
      ++views;
    }
    return Status::Ok();
  };

  std::string pipeline_json;
  if (options.pipeline() == "direct") {
    auto source = client::sources::CreateFrameSource(options.source(),
                                                     /*stereo_pairs=*/false);
    if (!source.ok())
      return Fail("source: " + source.status().ToString());
    std::printf("paintbrush-client %s: streaming %s\n",
                options.client_id().c_str(), (*source)->Describe().c_str());
    std::fflush(stdout);
    while ((*source)->HasNext() && keep_going()) {
      Result<client::sources::Frame> frame = (*source)->Next();
      if (!frame.ok())
        return Fail("source: " + frame.status().ToString(), 1);
      Result<RgbdFrame> rgbd = client::sources::ToRgbdFrame(*frame);
      if (!rgbd.ok())
        return Fail("source: " + rgbd.status().ToString(), 1);
      if (Status s = send_frame(FrameToProto(*rgbd, encoding)); !s.ok())
        return Fail(s.message(), 1);
    }
  } else {
    auto source = client::sources::CreateFrameSource(options.source(),
                                                     /*stereo_pairs=*/true);
    if (!source.ok())
      return Fail("source: " + source.status().ToString());
    auto pipeline = client::GlassesPipeline::Create((*source)->camera(),
                                                    (*source)->baseline_m());
    if (!pipeline.ok())
      return Fail("pipeline: " + pipeline.status().ToString());
    std::printf("paintbrush-client %s: glasses pipeline on %s\n",
                options.client_id().c_str(), (*source)->Describe().c_str());
    std::fflush(stdout);
    client::GlassesStats stats;
    std::map<std::string, int>
        class_votes; // what the beam hit since the last stroke ended
    uint64_t next_stroke_id = 1;
    const auto send_strokes =
        [&](const std::vector<client::laser::PointerStroke> &strokes) {
          for (const client::laser::PointerStroke &stroke : strokes) {
            const uint64_t id = next_stroke_id++;
            send_command(
                client::StrokeCommand(stroke, id, options.brush_radius_m()));
            ++stats.strokes;
            if (options.label_strokes_from_truth() && !class_votes.empty()) {
              auto best =
                  std::max_element(class_votes.begin(), class_votes.end(),
                                   [](const auto &a, const auto &b) {
                                     return a.second < b.second;
                                   });
              proto::Command label;
              label.mutable_label()->set_stroke_id(id);
              label.mutable_label()->set_class_name(best->first);
              send_command(label);
            }
            class_votes.clear();
          }
        };
    while ((*source)->HasNext() && keep_going()) {
      Result<client::sources::Frame> rig = (*source)->Next();
      if (!rig.ok())
        return Fail("source: " + rig.status().ToString(), 1);
      Result<client::GlassesOutput> out = (*pipeline)->Process(*rig);
      if (!out.ok())
        return Fail("pipeline: " + out.status().ToString(), 1);
      stats.Add(*rig, *out);
      if (out->laser.has_point && !rig->truth_laser_class.empty())
        ++class_votes[rig->truth_laser_class];
      if (!out->vo.lost) {
        proto::DepthFrame message = FrameToProto(out->frame, encoding);
        if (out->laser.has_point) {
          for (int k = 0; k < 3; ++k)
            message.add_laser_points_w(
                static_cast<float>(out->laser.point_W[k]));
        }
        if (Status s = send_frame(std::move(message)); !s.ok())
          return Fail(s.message(), 1);
      }
      send_strokes(out->finished_strokes);
    }
    send_strokes((*pipeline)->Flush());
    pipeline_json = ", " + stats.Json();
  }
  if (last_view && !options.view_out_dir().empty()) {
    if (Status s = SaveView(*last_view, options.view_out_dir()); !s.ok())
      return Fail(s.message(), 1);
    std::printf("paintbrush-client: last view written to %s/view_colour.png, "
                "view_depth.png, "
                "view_depth_vis.png\n",
                options.view_out_dir().c_str());
  }
  const DurationSummary rt = Summarise(round_trip_ms);
  std::string error_text;
  for (const auto &[code, count] : errors) {
    error_text += (error_text.empty() ? "" : ",") + std::string("\"") + code +
                  "\":" + std::to_string(count);
  }
  std::string command_error_text;
  for (const auto &[code, count] : command_errors) {
    command_error_text += (command_error_text.empty() ? "" : ",") +
                          std::string("\"") + code +
                          "\":" + std::to_string(count);
  }
  std::printf(
      "{\"client\": \"%s\", \"frames_sent\": %llu, \"frames_acked\": %llu, "
      "\"views\": %llu, "
      "\"last_view_hit_fraction\": %.4f, \"round_trip_ms_median\": %.2f, "
      "\"round_trip_ms_p95\": %.2f, \"errors\": {%s}, \"commands_sent\": %llu, "
      "\"command_errors\": {%s}%s}\n",
      options.client_id().c_str(), static_cast<unsigned long long>(sent),
      static_cast<unsigned long long>(acked),
      static_cast<unsigned long long>(views), last_hit_fraction, rt.median_ms,
      rt.p95_ms, error_text.c_str(),
      static_cast<unsigned long long>(commands_sent),
      command_error_text.c_str(), pipeline_json.c_str());
  if (acked != sent)
    return 3;
  return command_errors.empty() ? 0 : 4;
}
