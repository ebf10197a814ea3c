// paintbrush-client: streams frames from a source (simulated street, built-in room, datasets) to a
// paintbrush-server over DDS and saves the views it gets back.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "client/client_options.h"
#include "client/frame_source.h"
#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/remote_map_service.h"
#include "common/stage_timer.h"

namespace {

using namespace paintbrush;

int Fail(const std::string& message, int code = 2) {
  std::fprintf(stderr, "paintbrush-client: %s\n", message.c_str());
  return code;
}

// Writes the view as <dir>/view_colour.png, view_depth.png (16-bit mm) and view_depth_vis.png.
Status SaveView(const ViewImages& images, const std::string& dir) {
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
  const bool ok = cv::imwrite(dir + "/view_colour.png", images.shaded_bgr) &&
                  cv::imwrite(dir + "/view_depth.png", depth_mm) &&
                  cv::imwrite(dir + "/view_depth_vis.png", vis);
  return ok ? Status::Ok() : Status(StatusCode::kInternal, "cannot write PNG files in " + dir);
}

}  // namespace

int main(int argc, char** argv) {
  CommandLine cli("paintbrush-client",
                  "Streams depth frames with poses from a source to paintbrush-server over DDS "
                  "and saves the rendered views it gets back.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.ClientOptions)",
                ProjectRoot() + "/deploy/client.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides transport.domain_id");
  cli.AddOption("source", "source kind (street, room, 7scenes, sim_dataset), overrides source.kind");
  cli.AddOption("dataset", "dataset folder, overrides source.dataset_dir");
  cli.AddOption("frames", "frames to send, overrides source.max_frames");
  cli.AddOption("run-for", "seconds to run, overrides run_for_s");
  cli.AddOption("rate", "frames per second, overrides rate_hz");
  cli.AddOption("views-out", "folder for the last view PNGs, overrides view_out_dir");
  cli.AddOption("client-id", "client id, overrides client_id");
  cli.AddOption("session-id", "session id, overrides session_id");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  if (Status s = cli.Parse(argc, argv); !s.ok()) return Fail(s.message());
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  proto::ClientOptions options = client::DefaultClientOptions();
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok()) return Fail(s.message());
  const auto number = [&](const std::string& name, auto setter) -> Status {
    if (!cli.Has(name)) return Status::Ok();
    Result<double> v = cli.GetDouble(name);
    if (!v.ok()) return v.status();
    setter(*v);
    return Status::Ok();
  };
  for (const Status& s : {
           number("domain", [&](double v) { options.mutable_transport()->set_domain_id(static_cast<int>(v)); }),
           number("frames", [&](double v) { options.mutable_source()->set_max_frames(static_cast<int>(v)); }),
           number("run-for", [&](double v) { options.set_run_for_s(v); }),
           number("rate", [&](double v) { options.set_rate_hz(v); })}) {
    if (!s.ok()) return Fail(s.message());
  }
  if (cli.Has("source")) options.mutable_source()->set_kind(cli.Get("source"));
  if (cli.Has("dataset")) options.mutable_source()->set_dataset_dir(cli.Get("dataset"));
  if (cli.Has("views-out")) options.set_view_out_dir(cli.Get("views-out"));
  if (cli.Has("client-id")) options.set_client_id(cli.Get("client-id"));
  if (cli.Has("session-id")) options.set_session_id(cli.Get("session-id"));
  if (Status s = client::ValidateClientOptions(options); !s.ok()) return Fail(s.message());
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(options).c_str());
    return 0;
  }

  auto source = client::CreateFrameSource(options.source());
  if (!source.ok()) return Fail("source: " + source.status().ToString());
  auto service = RemoteMapService::Connect(options.transport(), options.session_id(),
                                           options.client_id(), options.connect_timeout_s());
  if (!service.ok()) return Fail(service.status().ToString(), 1);
  std::printf("paintbrush-client %s: streaming %s\n", options.client_id().c_str(),
              (*source)->Describe().c_str());
  std::fflush(stdout);

  FrameEncoding encoding;
  encoding.depth_png = options.depth_png();
  encoding.colour_jpeg = options.colour_jpeg();
  const auto start = std::chrono::steady_clock::now();
  const auto period = options.rate_hz() > 0
                          ? std::chrono::duration<double>(1.0 / options.rate_hz())
                          : std::chrono::duration<double>(0);
  auto next_send = start;
  uint64_t sent = 0, acked = 0, views = 0;
  std::map<std::string, uint64_t> errors;
  std::vector<double> round_trip_ms;
  std::optional<ViewImages> last_view;
  double last_hit_fraction = 0;
  while ((*source)->HasNext()) {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (options.run_for_s() > 0 && elapsed >= options.run_for_s()) break;
    if (options.source().max_frames() > 0 && sent >= static_cast<uint64_t>(options.source().max_frames())) break;
    Result<RgbdFrame> frame = (*source)->Next();
    if (!frame.ok()) return Fail("source: " + frame.status().ToString(), 1);
    std::this_thread::sleep_until(next_send);
    next_send += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    proto::DepthFrame message = FrameToProto(*frame, encoding);
    message.set_want_view(options.view_every() > 0 && sent % options.view_every() == 0);
    message.set_view_encoding(options.view_encoding());
    Stopwatch watch;
    FrameReply reply = (*service)->SubmitFrame(message);
    round_trip_ms.push_back(watch.ElapsedMs());
    ++sent;
    if (!reply.status.ok()) {
      ++errors[StatusCodeName(reply.status.code())];
      std::fprintf(stderr, "paintbrush-client: frame %llu refused: %s\n",
                   static_cast<unsigned long long>(frame->frame_index),
                   reply.status.ToString().c_str());
      continue;
    }
    ++acked;
    if (reply.view) {
      Result<ViewImages> images = DecodeViewImages(*reply.view);
      if (!images.ok()) return Fail("view: " + images.status().ToString(), 1);
      last_view = std::move(images).value();
      last_hit_fraction = reply.view->hit_fraction();
      ++views;
    }
  }
  if (last_view && !options.view_out_dir().empty()) {
    if (Status s = SaveView(*last_view, options.view_out_dir()); !s.ok()) return Fail(s.message(), 1);
    std::printf("paintbrush-client: last view written to %s/view_colour.png, view_depth.png, "
                "view_depth_vis.png\n", options.view_out_dir().c_str());
  }
  const DurationSummary rt = Summarise(round_trip_ms);
  std::string error_text;
  for (const auto& [code, count] : errors) {
    error_text += (error_text.empty() ? "" : ",") + std::string("\"") + code + "\":" + std::to_string(count);
  }
  std::printf("{\"client\": \"%s\", \"frames_sent\": %llu, \"frames_acked\": %llu, \"views\": %llu, "
              "\"last_view_hit_fraction\": %.4f, \"round_trip_ms_median\": %.2f, "
              "\"round_trip_ms_p95\": %.2f, \"errors\": {%s}}\n",
              options.client_id().c_str(), static_cast<unsigned long long>(sent),
              static_cast<unsigned long long>(acked), static_cast<unsigned long long>(views),
              last_hit_fraction, rt.median_ms, rt.p95_ms, error_text.c_str());
  return acked == sent ? 0 : 3;
}
