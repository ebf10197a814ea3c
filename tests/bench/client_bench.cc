// Bench suite "client": the glasses pipeline (client/glasses_pipeline.h) per 640×480 frame, on 60
// consecutive frames of the simulated street walk (seed 1, the scripted laser pointer on) that
// are rendered before timing: laser_ms (tracker on the IR pair), stereo_ms (support-point stereo
// with the laser prior, and depth), vo_ms (VO on the grey image and that depth), client_total_ms
// (the whole of GlassesPipeline::Process: stereo + VO + laser + strokes). Medians over all frames
// of all passes (--repeat, default 3; each pass starts a fresh pipeline).
#include <memory>
#include <vector>

#include "client/glasses_pipeline.h"
#include "client/sources/source_registry.h"
#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"

namespace paintbrush::bench {
namespace {

constexpr int kFirstFrame = 60;  // the first stroke of the script is under way
constexpr int kFrames = 60;

Result<Metrics> RunClientBench(const SuiteOptions& options) {
  proto::SourceOptions source_options;
  source_options.set_kind("street");
  source_options.set_seed(1);
  source_options.set_max_frames(kFirstFrame + kFrames);
  Result<std::unique_ptr<client::sources::FrameSource>> source =
      client::sources::CreateFrameSource(source_options);
  if (!source.ok()) return source.status();
  std::vector<client::sources::Frame> frames;
  Progress("client: rendering %d frames\n", kFrames);
  for (int n = 0; (*source)->HasNext(); ++n) {
    Result<client::sources::Frame> frame = (*source)->Next();
    if (!frame.ok()) return frame.status();
    if (n >= kFirstFrame) frames.push_back(std::move(frame).value());
  }
  const int passes = options.repeat > 0 ? options.repeat : 3;
  std::vector<double> laser_ms, stereo_ms, vo_ms, total_ms;
  int lost = 0, dots = 0;
  for (int pass = 0; pass < passes; ++pass) {
    Result<std::unique_ptr<client::GlassesPipeline>> pipeline =
        client::GlassesPipeline::Create((*source)->camera(), (*source)->baseline_m());
    if (!pipeline.ok()) return pipeline.status();
    for (const client::sources::Frame& frame : frames) {
      Result<client::GlassesOutput> out = (*pipeline)->Process(frame);
      if (!out.ok()) return out.status();
      laser_ms.push_back(out->timing.laser_ms);
      stereo_ms.push_back(out->timing.stereo_ms);
      vo_ms.push_back(out->timing.vo_ms);
      total_ms.push_back(out->timing.total_ms);
      lost += out->vo.lost;
      dots += out->laser.has_point;
    }
  }
  const DurationSummary vo = Summarise(vo_ms), las = Summarise(laser_ms),
                        stereo = Summarise(stereo_ms), total = Summarise(total_ms);
  Progress("client: %d passes × %d frames; %d lost VO frames, %d triangulated dots\n", passes,
           kFrames, lost, dots);
  return Metrics{
      {"vo_ms", vo.median_ms},
      {"vo_ms_p95", vo.p95_ms},
      {"laser_ms", las.median_ms},
      {"laser_ms_p95", las.p95_ms},
      {"stereo_ms", stereo.median_ms},
      {"client_total_ms", total.median_ms},
      {"client_total_ms_p95", total.p95_ms},
      {"frames", static_cast<double>(vo_ms.size())},
      {"vo_lost_frames", static_cast<double>(lost)},
  };
}

}  // namespace

Suite ClientBenchSuite() {
  return {"client",
          "glasses pipeline per 640×480 street frame: laser_ms, stereo_ms, vo_ms (on stereo "
          "depth), client_total_ms = the whole pipeline (stereo + VO + laser + strokes)",
          {"repeat"},
          RunClientBench};
}

}  // namespace paintbrush::bench
