// paintbrush-sim: renders the simulated glasses walking down the street world, writes a dataset
// folder (PNG images + manifest.pbtxt, see client/sim/sim_dataset.h) and a contact sheet PNG
// (left, right, IR with the laser dot, depth, labels, hard-case mask) for a person to look at.
// With --bench it also prints render speed on one thread and on all threads.
#include <chrono>
#include <cstdio>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "client/sim/sim_dataset.h"
#include "client/sim/street_simulator.h"
#include "common/cli.h"

namespace {

using namespace paintbrush;
using namespace paintbrush::client::sim;

int Fail(const std::string& message, int code = 2) {
  std::fprintf(stderr, "paintbrush-sim: %s\n", message.c_str());
  return code;
}

void Caption(cv::Mat* tile, const std::string& text) {
  cv::putText(*tile, text, {10, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar(0, 0, 0), 4,
              cv::LINE_AA);
  cv::putText(*tile, text, {10, 28}, cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar(255, 255, 255), 2,
              cv::LINE_AA);
}

cv::Mat DepthImage(const cv::Mat& depth_m, double max_m) {
  cv::Mat grey, out;
  depth_m.convertTo(grey, CV_8UC1, 255.0 / max_m);
  cv::applyColorMap(grey, out, cv::COLORMAP_TURBO);
  out.setTo(cv::Scalar(0, 0, 0), depth_m <= 0);
  return out;
}

// Left image greyed, textureless patches tinted blue, over-exposed ones red.
cv::Mat MaskImage(const SimFrame& frame) {
  cv::Mat grey, out;
  cv::cvtColor(frame.left_bgr, grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(grey, out, cv::COLOR_GRAY2BGR);
  out *= 0.6;
  for (int v = 0; v < out.rows; ++v) {
    for (int u = 0; u < out.cols; ++u) {
      const uchar m = frame.hard_mask.at<uchar>(v, u);
      cv::Vec3b& p = out.at<cv::Vec3b>(v, u);
      if (m & kMaskTextureless) p = cv::Vec3b(255, p[1], p[2] / 2);
      if (m & kMaskOverexposed) p = cv::Vec3b(p[0] / 2, p[1] / 2, 255);
    }
  }
  return out;
}

cv::Mat ContactSheet(const SimFrame& frame, const World& world) {
  cv::Mat ir[2];
  const cv::Mat* ir_in[2] = {&frame.ir_left, &frame.ir_right};
  for (int cam = 0; cam < 2; ++cam) {
    cv::cvtColor(*ir_in[cam], ir[cam], cv::COLOR_GRAY2BGR);
    if (frame.laser.hit && frame.laser.visible[cam]) {
      const cv::Point c(cvRound(frame.laser.pixel[cam].x()), cvRound(frame.laser.pixel[cam].y()));
      cv::circle(ir[cam], c, 14, cv::Scalar(0, 255, 0), 1, cv::LINE_AA);
    }
  }
  cv::Mat left = frame.left_bgr.clone(), right = frame.right_bgr.clone();
  cv::Mat depth = DepthImage(frame.depth_m, 40.0);
  cv::Mat labels = world.ColouriseClasses(frame.class_id);
  cv::Mat mask = MaskImage(frame);
  Caption(&left, "left");
  Caption(&right, "right (baseline " + std::to_string(int(frame.baseline_m * 100)) + " cm)");
  std::string laser = "IR left";
  if (frame.laser.hit) {
    laser += ": dot on " + world.ClassName(frame.laser.class_id) +
             (frame.laser.visible[0] ? " (circled)" : " (not visible)");
  } else {
    laser += frame.laser.on ? ": dot in the sky" : ": laser off";
  }
  Caption(&ir[0], laser);
  Caption(&ir[1], "IR right");
  Caption(&depth, "depth 0-40 m (black: sky)");
  Caption(&mask, "blue: textureless, red: over-exposed");
  int y = 60;
  for (const ClassInfo& c : world.classes()) {
    cv::rectangle(labels, {10, y - 14}, {28, y + 2}, cv::Scalar(c.colour_bgr), cv::FILLED);
    cv::rectangle(labels, {10, y - 14}, {28, y + 2}, cv::Scalar(255, 255, 255), 1);
    cv::putText(labels, c.name, {34, y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 3);
    cv::putText(labels, c.name, {34, y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1);
    y += 20;
  }
  Caption(&labels, "classes");
  cv::Mat top, middle, bottom, sheet;
  cv::hconcat(left, right, top);
  cv::hconcat(ir[0], ir[1], middle);
  cv::hconcat(std::vector<cv::Mat>{depth, labels}, bottom);
  cv::Mat rows[] = {top, middle, bottom};
  cv::vconcat(rows, 3, sheet);
  cv::Mat masked;
  cv::hconcat(mask, cv::Mat(mask.size(), CV_8UC3, cv::Scalar(40, 40, 40)), masked);
  cv::vconcat(sheet, masked, sheet);
  return sheet;
}

}  // namespace

int main(int argc, char** argv) {
  CommandLine cli("paintbrush-sim",
                  "Renders the simulated stereo glasses walking along the street world: writes a "
                  "dataset folder and a contact sheet PNG.");
  cli.AddOption("out", "dataset folder to create (must be empty or absent)", "sim-street");
  cli.AddOption("frames", "frames to write", "30");
  cli.AddOption("start", "index of the first frame", "0");
  cli.AddOption("stride", "write every Nth frame", "1");
  cli.AddOption("seed", "world, walk and noise seed", "1");
  cli.AddOption("width", "image width (px)", "640");
  cli.AddOption("height", "image height (px)", "480");
  cli.AddOption("focal", "focal length (px)", "500");
  cli.AddOption("baseline", "stereo baseline (m)", "0.22");
  cli.AddOption("sheet", "contact sheet PNG (default <out>/contact_sheet.png)");
  cli.AddOption("bench", "also time this many full stereo + IR + GT sets on 1 and on all threads", "0");
  cli.AddFlag("help", "show this help");
  if (Status s = cli.Parse(argc, argv); !s.ok()) return Fail(s.message() + "\n" + cli.Usage());
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  auto frames = cli.GetInt("frames"), start = cli.GetInt("start"), stride = cli.GetInt("stride");
  auto seed = cli.GetInt("seed"), width = cli.GetInt("width"), height = cli.GetInt("height");
  auto focal = cli.GetDouble("focal"), baseline = cli.GetDouble("baseline");
  auto bench = cli.GetInt("bench");
  for (const Status* s : {&frames.status(), &start.status(), &stride.status(), &seed.status(),
                          &width.status(), &height.status(), &focal.status(), &baseline.status(),
                          &bench.status()}) {
    if (!s->ok()) return Fail(s->message());
  }
  if (*frames < 1 || *start < 0 || *stride < 1 || *seed < 0 || *bench < 0) {
    return Fail("frames and stride must be ≥ 1; start, seed and bench ≥ 0");
  }
  StreetSimOptions options;
  options.seed = static_cast<uint32_t>(*seed);
  options.rig.width = *width;
  options.rig.height = *height;
  options.rig.focal_px = *focal;
  options.rig.baseline_m = *baseline;
  Result<std::unique_ptr<StreetSimulator>> sim = StreetSimulator::Create(options);
  if (!sim.ok()) return Fail(sim.status().ToString());
  const StreetSimulator& simulator = **sim;
  const std::string out = cli.Get("out");
  auto writer = SimDatasetWriter::Open(out, "street", options.seed, simulator.world(),
                                       simulator.rig().camera(), options.rig.baseline_m,
                                       options.rate_hz);
  if (!writer.ok()) return Fail(writer.status().ToString());

  std::printf("street world seed=%u: %zu primitives, %zu objects, %d grid cells\n", options.seed,
              simulator.world().primitives().size(), simulator.world().objects().size(),
              simulator.world().grid_cells());
  SimFrame sheet_frame;
  int best_score = -1;
  for (int k = 0; k < *frames; ++k) {
    const uint64_t i = static_cast<uint64_t>(*start) + static_cast<uint64_t>(k) * *stride;
    SimFrame frame = simulator.Frame(i);
    if (Status s = (*writer)->Add(frame); !s.ok()) return Fail(s.ToString());
    // The contact sheet shows a frame where the dot is visible in both cameras, if any.
    const int score = (frame.laser.hit ? 1 : 0) + (frame.laser.visible[0] ? 2 : 0) +
                      (frame.laser.visible[1] ? 2 : 0);
    if (score > best_score) {
      best_score = score;
      sheet_frame = frame;
    }
  }
  if (Status s = (*writer)->Finish(); !s.ok()) return Fail(s.ToString());
  const std::string sheet_path = cli.Has("sheet") ? cli.Get("sheet") : out + "/contact_sheet.png";
  if (!cv::imwrite(sheet_path, ContactSheet(sheet_frame, simulator.world()))) {
    return Fail("cannot write " + sheet_path);
  }
  std::printf("wrote %d frames to %s, contact sheet (frame %llu) %s\n", *frames, out.c_str(),
              static_cast<unsigned long long>(sheet_frame.index), sheet_path.c_str());

  if (*bench > 0) {
    const int threads = cv::getNumThreads();
    for (int n : {1, threads}) {
      cv::setNumThreads(n);
      const auto t0 = std::chrono::steady_clock::now();
      for (int k = 0; k < *bench; ++k) simulator.Frame(static_cast<uint64_t>(100 + 7 * k));
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("sim_stereo_fps threads=%d: %.2f (%d sets of %dx%d stereo RGB + IR + GT)\n", n,
                  *bench / s, *bench, options.rig.width, options.rig.height);
    }
    cv::setNumThreads(threads);
  }
  return 0;
}
