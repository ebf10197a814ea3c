#include "client/robot_client.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <thread>

#include "client/commands.h"
#include "client/layer_plot.h"
#include "client/object_layer_subscriber.h"
#include "client/pacer.h"
#include "client/sources/scan_source.h"
#include "common/frame_codec.h"
#include "common/objects/detector_options.h"
#include "common/objects/object_detectors.h"
#include "common/options.h"
#include "common/stage_timer.h"

namespace paintbrush::client {
namespace {

using Clock = std::chrono::steady_clock;

// Detections go out under their own sequence numbers, far above the connection's own (commands,
// joins), so that the answers the connection keeps by sequence number never mix.
constexpr uint64_t kDetectionSeqBase = uint64_t{1} << 48;
// How long the robot waits at the end for the server's layer to include its last detections.
constexpr double kFinalLayerWaitS = 5.0;

std::string CountsJson(const std::map<std::string, uint64_t>& counts) {
  std::string text;
  for (const auto& [code, count] : counts) {
    text += (text.empty() ? "" : ",") + std::string("\"") + code + "\":" + std::to_string(count);
  }
  return text;
}

Result<objects::ObjectDetectors> LoadDetectors(const proto::ClientOptions& options) {
  std::string path = options.detectors_config();
  if (!path.empty() && path.front() != '/') path = ProjectRoot() + "/" + path;
  Result<proto::ObjectsOptions> loaded =
      path.empty() ? objects::CompleteObjectsOptions(objects::DefaultObjectsOptions())
                   : objects::LoadObjectsOptions(path);
  if (!loaded.ok())
    return Status(loaded.status().code(), "detectors: " + loaded.status().message());
  return objects::ObjectDetectors::Create(*loaded);
}

// Sends one scan's detections and waits for the server's answer.
class DetectionSender {
 public:
  DetectionSender(const proto::ClientOptions& options, RemoteMapService* service)
      : options_(options), service_(service) {}

  Status Send(const proto::Detections& detections) {
    transport::Envelope envelope;
    envelope.session_id = options_.session_id();
    envelope.client_id = options_.client_id();
    envelope.seq = next_seq_++;
    envelope.stamp_ns = WallClockNs();
    envelope.kind = static_cast<int32_t>(transport::MessageKind::kDetections);
    envelope.payload = detections.SerializeAsString();
    Result<proto::Status> answer =
        service_->SendRawAndWait(transport::MessageKind::kDetections, envelope);
    if (!answer.ok()) return answer.status();
    return Status(static_cast<StatusCode>(answer->code()), answer->message());
  }

 private:
  const proto::ClientOptions& options_;
  RemoteMapService* const service_;
  uint64_t next_seq_ = kDetectionSeqBase;
};

bool KeepGoing(const proto::ClientOptions& options, Clock::time_point start) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  return !(options.run_for_s() > 0 && elapsed >= options.run_for_s());
}

// The scans: detect, send, count.
Status StreamScans(const proto::ClientOptions& options, sources::ScanSource& source,
                   const objects::ObjectDetectors& detectors, RemoteMapService* service,
                   RobotSummary* summary) {
  DetectionSender sender(options, service);
  Pacer pacer(options.rate_hz());
  const auto start = Clock::now();
  while (source.HasNext() && KeepGoing(options, start)) {
    pacer.Wait();
    Result<sources::ScanFrame> scan = source.Next();
    if (!scan.ok()) return Status(scan.status().code(), "source: " + scan.status().message());
    Stopwatch detect_watch;
    const std::vector<objects::Detection> found = detectors.Detect(
        objects::MakeLevelCloud(scan->scan, scan->sensor_height_m), {scan->T_W_S, nullptr});
    summary->detect_ms.push_back(detect_watch.ElapsedMs());
    ++summary->scans;
    summary->detections += found.size();
    Stopwatch round_trip;
    const Status answer = sender.Send(DetectionsToProto(found, scan->T_W_S, scan->sensor_height_m,
                                                        scan->scan.stamp_ns, scan->index));
    summary->round_trip_ms.push_back(round_trip.ElapsedMs());
    if (answer.code() == StatusCode::kUnavailable) return answer;  // the server is gone
    if (answer.ok()) {
      ++summary->acked;
    } else {
      ++summary->errors[StatusCodeName(answer.code())];
      std::fprintf(stderr, "paintbrush-client: detections of scan %llu refused: %s\n",
                   static_cast<unsigned long long>(scan->index), answer.ToString().c_str());
    }
  }
  return Status::Ok();
}

// The layer read back, printed and written to layer_out_dir.
Status ReportLayer(const proto::ClientOptions& options, const RobotSummary& summary,
                   ObjectLayerSubscriber& subscriber, size_t* objects) {
  const auto applied = [&] {
    return subscriber.latest() && subscriber.latest()->detections_applied() >= summary.acked;
  };
  const auto deadline = Clock::now() + std::chrono::duration<double>(kFinalLayerWaitS);
  while (!applied() && Clock::now() < deadline) subscriber.WaitForLayer(0, 0.1);
  if (!subscriber.latest()) {
    std::printf("paintbrush-client: no object layer published within %.0f s\n", kFinalLayerWaitS);
    return Status::Ok();
  }
  const proto::ObjectLayer& layer = *subscriber.latest();
  *objects = static_cast<size_t>(layer.objects_size());
  const std::string table = LayerTable(layer);
  std::printf("%s", table.c_str());
  std::fflush(stdout);
  if (options.layer_out_dir().empty()) return Status::Ok();
  std::error_code ec;
  std::filesystem::create_directories(options.layer_out_dir(), ec);
  if (ec) return {StatusCode::kInvalidArgument, "cannot create " + options.layer_out_dir()};
  std::ofstream(options.layer_out_dir() + "/object_layer.txt") << table;
  if (options.source().kind() != "office_lidar") return Status::Ok();
  const std::string png = options.layer_out_dir() + "/object_layer.png";
  if (Status s = PlotOfficeLayer(options.source().seed(), layer, png); !s.ok()) return s;
  std::printf("paintbrush-client: object layer drawn over the office's truth in %s\n", png.c_str());
  return Status::Ok();
}

}  // namespace

proto::Detections DetectionsToProto(const std::vector<objects::Detection>& detections,
                                    const Eigen::Isometry3d& T_W_S, float sensor_height_m,
                                    int64_t stamp_ns, uint64_t scan_index) {
  proto::Detections out;
  out.set_stamp_ns(stamp_ns);
  *out.mutable_t_w_s() = PoseToProto(T_W_S);
  out.set_sensor_height_m(sensor_height_m);
  out.set_scan_index(scan_index);
  for (const objects::Detection& d : detections) {
    proto::Detection* m = out.add_detections();
    m->set_class_name(d.label);
    const Eigen::Vector3d p_W = T_W_S * Eigen::Vector3d(d.position_S.x(), d.position_S.y(), 0.0);
    for (int k = 0; k < 3; ++k) m->add_position_w(static_cast<float>(p_W[k]));
    m->set_size_m(d.width_m);
    m->set_confidence(d.parts == 1 ? 0.75f : 1.0f);
    m->set_parts(d.parts);
    m->set_top_layer_hit(d.top_layer_hit);
  }
  return out;
}

Result<RobotSummary> RunRobot(const proto::ClientOptions& options,
                              const std::vector<proto::Command>& commands,
                              RemoteMapService* service) {
  Result<std::unique_ptr<sources::ScanSource>> source = sources::CreateScanSource(options.source());
  if (!source.ok()) return Status(source.status().code(), "source: " + source.status().message());
  Result<objects::ObjectDetectors> detectors = LoadDetectors(options);
  if (!detectors.ok()) return detectors.status();
  Result<std::unique_ptr<ObjectLayerSubscriber>> subscriber =
      ObjectLayerSubscriber::Create(options.transport(), service->server_writer());
  if (!subscriber.ok()) return subscriber.status();
  std::printf("paintbrush-client %s (robot): detectors on %s\n", options.client_id().c_str(),
              (*source)->Describe().c_str());
  std::fflush(stdout);
  RobotSummary summary;
  if (Status s = StreamScans(options, **source, *detectors, service, &summary); !s.ok()) return s;
  for (const proto::Command& command : commands) {
    const Status answer = service->SendCommand(command);
    std::printf("paintbrush-client: %s -> %s\n", DescribeCommand(command).c_str(),
                answer.ok() ? answer.message().c_str() : answer.ToString().c_str());
    if (!answer.ok()) ++summary.errors[StatusCodeName(answer.code())];
  }
  if (Status s = ReportLayer(options, summary, **subscriber, &summary.layer_objects); !s.ok())
    return s;
  return summary;
}

std::string RobotSummaryJson(const proto::ClientOptions& options, const RobotSummary& summary) {
  const DurationSummary detect = Summarise(summary.detect_ms);
  const DurationSummary rt = Summarise(summary.round_trip_ms);
  char text[512];
  std::snprintf(text, sizeof(text),
                "{\"client\": \"%s\", \"role\": \"robot\", \"scans\": %llu, \"detections\": %llu, "
                "\"detections_acked\": %llu, \"detect_ms_median\": %.2f, "
                "\"round_trip_ms_median\": %.2f, \"layer_objects\": %zu, \"errors\": {",
                options.client_id().c_str(), static_cast<unsigned long long>(summary.scans),
                static_cast<unsigned long long>(summary.detections),
                static_cast<unsigned long long>(summary.acked), detect.median_ms, rt.median_ms,
                summary.layer_objects);
  return text + CountsJson(summary.errors) + "}}";
}

}  // namespace paintbrush::client
