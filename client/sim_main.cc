// paintbrush-sim: writes a short simulated dataset and a contact sheet PNG for a person to look at.
// - street: the stereo glasses walking the street world: a rig dataset folder (PNG images +
//   manifest.pbtxt, client/sim/sim_dataset.h); the sheet shows left, right, IR with the laser dot,
//   depth, labels and the hard-case mask of one frame.
// - office: the VLP-16 robot driving through the office world: a LiDAR dataset folder (PLY scans
//   + manifest.pbtxt with poses and object ground truth, client/sim/lidar_dataset.h); the sheet
//   shows a bird's-eye view of a scan over the ground-truth footprints, the robot's camera view
//   and the range image.
// Options load from deploy/sim.pbtxt (paintbrush.proto.SimOptions); flags override them.
#include <chrono>
#include <cstdio>
#include <functional>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "client/datasets/lidar_dataset.h"
#include "client/datasets/sim_dataset.h"
#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "client/sim/street_simulator.h"
#include "common/cli.h"
#include "common/options.h"
#include "proto/sim_options.pb.h"

namespace {

using namespace paintbrush;
using namespace paintbrush::client::sim;
using paintbrush::LidarPoint;
using paintbrush::Vlp16;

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
    cv::putText(labels, c.name, {34, y}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255),
                1);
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

// Street: the rig dataset and its contact sheet.
int RunStreet(const proto::SimOptions& o, const std::string& out, const std::string& sheet_path,
              int bench) {
  StreetSimOptions options;
  options.seed = o.seed();
  options.rig.width = o.rig().width();
  options.rig.height = o.rig().height();
  options.rig.focal_px = o.rig().focal_px();
  options.rig.baseline_m = o.rig().baseline_m();
  Result<std::unique_ptr<StreetSimulator>> sim = StreetSimulator::Create(options);
  if (!sim.ok()) return Fail(sim.status().ToString());
  const StreetSimulator& simulator = **sim;
  auto writer =
      SimDatasetWriter::Open(out, "street", options.seed, simulator.world(),
                             simulator.rig().camera(), options.rig.baseline_m, options.rate_hz);
  if (!writer.ok()) return Fail(writer.status().ToString());

  std::printf("street world seed=%u: %zu primitives, %zu objects\n", options.seed,
              simulator.world().primitives().size(), simulator.world().objects().size());
  SimFrame sheet_frame;
  int best_score = -1;
  for (int k = 0; k < o.count(); ++k) {
    const uint64_t i = static_cast<uint64_t>(o.start()) + static_cast<uint64_t>(k) * o.stride();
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
  if (!cv::imwrite(sheet_path, ContactSheet(sheet_frame, simulator.world()))) {
    return Fail("cannot write " + sheet_path);
  }
  std::printf("wrote %d frames to %s, contact sheet (frame %llu) %s\n", o.count(), out.c_str(),
              static_cast<unsigned long long>(sheet_frame.index), sheet_path.c_str());

  if (bench > 0) {
    const int threads = cv::getNumThreads();
    for (int n : {1, threads}) {
      cv::setNumThreads(n);
      const auto t0 = std::chrono::steady_clock::now();
      for (int k = 0; k < bench; ++k) simulator.Frame(static_cast<uint64_t>(100 + 7 * k));
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("sim_stereo_fps threads=%d: %.2f (%d sets of %dx%d stereo RGB + IR + GT)\n", n,
                  bench / s, bench, options.rig.width, options.rig.height);
    }
    cv::setNumThreads(threads);
  }
  return 0;
}

// Bird's-eye view of one scan (world frame) over the ground-truth footprints and the robot path.
cv::Mat BirdsEye(const OfficeScene& scene, const SimLidarScan& scan,
                 const std::vector<Eigen::Vector2d>& path) {
  constexpr double kPxPerM = 40, kMarginPx = 20;
  const int width = static_cast<int>(OfficeLayout::kLengthM * kPxPerM + 2 * kMarginPx);
  const int height = static_cast<int>(OfficeLayout::kWidthM * kPxPerM + 2 * kMarginPx);
  cv::Mat out(height, width, CV_8UC3, cv::Scalar(30, 30, 30));
  const auto px = [&](const Eigen::Vector2d& p) {
    return cv::Point2f(static_cast<float>(kMarginPx + p.x() * kPxPerM),
                       static_cast<float>(height - kMarginPx - p.y() * kPxPerM));
  };
  for (size_t k = 0; k + 1 <= path.size(); ++k) {
    cv::line(out, px(path[k]), px(path[(k + 1) % path.size()]), cv::Scalar(90, 90, 90), 1,
             cv::LINE_AA);
  }
  const World& world = scene.world;
  // Walls in dark grey under everything.
  for (const Primitive& prim : world.primitives()) {
    if (prim.class_id != kOfficeWall || prim.shape != Shape::kBox) continue;
    const Eigen::Vector3d h = prim.R_W_P.cwiseAbs() * prim.half_extents;
    cv::rectangle(out, px(prim.centre_W.head<2>() - h.head<2>()),
                  px(prim.centre_W.head<2>() + h.head<2>()), cv::Scalar(70, 70, 70), cv::FILLED);
  }
  const auto colour_of = [&](uint8_t class_id) {
    for (const ClassInfo& c : world.classes()) {
      if (c.id == class_id) return cv::Scalar(c.colour_bgr);
    }
    return cv::Scalar(255, 0, 255);
  };
  for (size_t k = 0; k < scan.scan.points.size(); ++k) {
    const LidarPoint& p = scan.scan.points[k];
    if (p.range_m <= 0) continue;
    const Eigen::Vector3d p_W = scan.T_W_S * p.p_S.cast<double>();
    const cv::Point2f c = px(p_W.head<2>());
    if (c.x >= 0 && c.y >= 0 && c.x < width && c.y < height) {
      const cv::Scalar colour = colour_of(scan.class_id[k]);
      out.at<cv::Vec3b>(static_cast<int>(c.y), static_cast<int>(c.x)) =
          cv::Vec3b(static_cast<uchar>(colour[0]), static_cast<uchar>(colour[1]),
                    static_cast<uchar>(colour[2]));
    }
  }
  for (const WorldObject& o : world.objects()) {
    const cv::RotatedRect box(px(o.centre_W.head<2>()),
                              cv::Size2f(static_cast<float>(2 * o.half_extents.x() * kPxPerM),
                                         static_cast<float>(2 * o.half_extents.y() * kPxPerM)),
                              static_cast<float>(-o.yaw * 180.0 / CV_PI));
    cv::Point2f corners[4];
    box.points(corners);
    for (int c = 0; c < 4; ++c) {
      cv::line(out, corners[c], corners[(c + 1) % 4], colour_of(o.class_id), 1, cv::LINE_AA);
    }
  }
  cv::circle(out, px(scan.T_W_S.translation().head<2>()), 6, cv::Scalar(0, 255, 255), 2,
             cv::LINE_AA);
  Caption(&out, "scan " + std::to_string(scan.scan_index) +
                    " from above (points by class), ground-truth footprints, robot path");
  int y = 60;
  for (const ClassInfo& c : world.classes()) {
    if (c.id == world.background_class()) continue;
    cv::rectangle(out, {width - 170, y - 12}, {width - 156, y + 2}, cv::Scalar(c.colour_bgr),
                  cv::FILLED);
    cv::putText(out, c.name, {width - 150, y}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(255, 255, 255), 1);
    y += 18;
  }
  return out;
}

// Range image of a scan: rings top (highest) to bottom, azimuth left to right.
cv::Mat RangeImage(const SimLidarScan& scan, int width) {
  const int sequences = static_cast<int>(scan.scan.points.size() / Vlp16::kLasers);
  cv::Mat range(Vlp16::kLasers, sequences, CV_32FC1, cv::Scalar(0));
  for (size_t k = 0; k < scan.scan.points.size(); ++k) {
    const LidarPoint& p = scan.scan.points[k];
    range.at<float>(Vlp16::kLasers - 1 - p.ring, static_cast<int>(k / Vlp16::kLasers)) = p.range_m;
  }
  cv::Mat grey, out;
  range.convertTo(grey, CV_8UC1, 255.0 / 15.0);
  cv::applyColorMap(grey, out, cv::COLORMAP_TURBO);
  out.setTo(cv::Scalar(0, 0, 0), range <= 0);
  cv::resize(out, out, cv::Size(width, 16 * 8), 0, 0, cv::INTER_NEAREST);
  Caption(&out, "range image 0-15 m (rings bottom to top, azimuth 0-360)");
  return out;
}

// Office: the LiDAR dataset and its contact sheet.
int RunOffice(const proto::SimOptions& o, const std::string& out, const std::string& sheet_path) {
  LidarSimOptions lidar_options;
  lidar_options.azimuth_step_deg = o.lidar().azimuth_step_deg();
  lidar_options.rate_hz = o.lidar().rate_hz();
  lidar_options.range_noise_m = o.lidar().range_noise_m();
  lidar_options.max_range_m = o.lidar().max_range_m();
  lidar_options.mount_height_m = o.lidar().mount_height_m();
  Result<LidarSimulator> lidar = LidarSimulator::Create(lidar_options);
  if (!lidar.ok()) return Fail(lidar.status().ToString());
  RobotTrajectoryOptions robot_options;
  robot_options.speed_mps = o.lidar().robot_speed_mps();
  const std::vector<Eigen::Vector2d> path = OfficeRobotPath(o.seed());
  Result<RobotTrajectory> robot = RobotTrajectory::Create(path, robot_options);
  if (!robot.ok()) return Fail(robot.status().ToString());
  OfficeScene scene = BuildOfficeScene(o.seed(), 0);
  auto writer = LidarDatasetWriter::Open(out, "office", o.seed(), scene.world, lidar_options);
  if (!writer.ok()) return Fail(writer.status().ToString());
  std::printf(
      "office world seed=%u: %.0f m² floor, %zu primitives, %zu objects; robot loop %.1f m\n",
      o.seed(), scene.floor_area_m2, scene.world.primitives().size(), scene.world.objects().size(),
      robot->LoopLengthM());
  SimLidarScan sheet_scan;
  OfficeScene sheet_scene = scene;
  for (int k = 0; k < o.count(); ++k) {
    const uint64_t i = static_cast<uint64_t>(o.start()) + static_cast<uint64_t>(k) * o.stride();
    // People walk: the world (and its ground truth) at the scan's start; within one 0.1 s sweep
    // a walker moves 12 cm, which the model leaves out.
    scene = BuildOfficeScene(o.seed(), lidar->ScanStartS(i));
    SimLidarScan scan = lidar->Scan(scene.world, *robot, i, o.seed());
    google::protobuf::RepeatedPtrField<proto::SimObject> objects;
    ExportOfficeObjects(scene, &objects);
    if (Status s = (*writer)->Add(scan, objects); !s.ok()) return Fail(s.ToString());
    if (k == o.count() / 2) {
      sheet_scan = std::move(scan);
      sheet_scene = scene;
    }
  }
  if (Status s = (*writer)->Finish(); !s.ok()) return Fail(s.ToString());

  // The robot's view forward from the sensor (camera axes: x right = −y_S, y down = −z_S,
  // z forward = x_S).
  PinholeCamera camera;
  camera.width = 600;
  camera.height = 450;
  camera.fx = camera.fy = 300;
  camera.cx = 299.5;
  camera.cy = 224.5;
  Eigen::Matrix3d R_S_C;
  R_S_C.col(0) = -Eigen::Vector3d::UnitY();
  R_S_C.col(1) = -Eigen::Vector3d::UnitZ();
  R_S_C.col(2) = Eigen::Vector3d::UnitX();
  Eigen::Isometry3d T_W_C = sheet_scan.T_W_S;
  T_W_C.linear() = sheet_scan.T_W_S.linear() * R_S_C;
  const ViewRender view = sheet_scene.world.Render(camera, T_W_C, {.colour = true, .ir = false});
  cv::Mat colour = view.colour_bgr.clone(),
          labels = sheet_scene.world.ColouriseClasses(view.class_id);
  Caption(&colour, "robot camera at the LiDAR (0.4 m)");
  Caption(&labels, "classes");
  const cv::Mat birds = BirdsEye(sheet_scene, sheet_scan, path);
  cv::Mat row, sheet;
  cv::hconcat(colour, labels, row);
  cv::Mat padded(row.rows, birds.cols, CV_8UC3, cv::Scalar(30, 30, 30));
  row.copyTo(padded(cv::Rect(0, 0, std::min(row.cols, birds.cols), row.rows)));
  cv::Mat rows[] = {birds, padded, RangeImage(sheet_scan, birds.cols)};
  cv::vconcat(rows, 3, sheet);
  if (!cv::imwrite(sheet_path, sheet)) return Fail("cannot write " + sheet_path);
  std::printf("wrote %d scans (%zu points each) to %s, contact sheet (scan %llu) %s\n", o.count(),
              lidar->points_per_scan(), out.c_str(),
              static_cast<unsigned long long>(sheet_scan.scan_index), sheet_path.c_str());
  return 0;
}

proto::SimOptions DefaultSimOptions() {
  proto::SimOptions o;
  o.set_world("street");
  o.set_seed(1);
  o.set_count(30);
  o.set_start(0);
  o.set_stride(1);
  o.mutable_rig()->set_width(640);
  o.mutable_rig()->set_height(480);
  o.mutable_rig()->set_focal_px(500);
  o.mutable_rig()->set_baseline_m(0.22);
  proto::SimLidarOptions* l = o.mutable_lidar();
  l->set_azimuth_step_deg(0.2);
  l->set_rate_hz(10);
  l->set_range_noise_m(0.03);
  l->set_max_range_m(100);
  l->set_mount_height_m(0.40);
  l->set_robot_speed_mps(0.8);
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  CommandLine cli("paintbrush-sim",
                  "Writes a short simulated dataset and a contact sheet PNG: the stereo glasses "
                  "walking the street world, or the VLP-16 robot driving through the office.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.SimOptions)",
                ProjectRoot() + "/deploy/sim.pbtxt");
  cli.AddOption("world", "street or office, overrides world");
  cli.AddOption("out", "dataset folder to create (must be empty or absent), overrides out_dir");
  cli.AddOption("count", "frames (street) or scans (office) to write, overrides count");
  cli.AddOption("start", "index of the first frame or scan, overrides start");
  cli.AddOption("stride", "write every Nth, overrides stride");
  cli.AddOption("seed", "world, trajectory and noise seed, overrides seed");
  cli.AddOption("width", "image width (px), overrides rig.width");
  cli.AddOption("height", "image height (px), overrides rig.height");
  cli.AddOption("focal", "focal length (px), overrides rig.focal_px");
  cli.AddOption("baseline", "stereo baseline (m), overrides rig.baseline_m");
  cli.AddOption("sheet", "contact sheet PNG, overrides sheet");
  cli.AddOption("bench", "street: also time this many stereo + IR + GT sets on 1 and all threads",
                "0");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  if (Status s = cli.Parse(argc, argv); !s.ok()) return Fail(s.message() + "\n" + cli.Usage());
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  proto::SimOptions o = DefaultSimOptions();
  if (Status s = MergeOptionsFile(cli.Get("config"), &o); !s.ok()) return Fail(s.message());
  if (cli.Has("world")) o.set_world(cli.Get("world"));
  if (cli.Has("out")) o.set_out_dir(cli.Get("out"));
  if (cli.Has("sheet")) o.set_sheet(cli.Get("sheet"));
  const std::pair<const char*, std::function<void(double)>> numbers[] = {
      {"count", [&](double v) { o.set_count(static_cast<int>(v)); }},
      {"start", [&](double v) { o.set_start(static_cast<int>(v)); }},
      {"stride", [&](double v) { o.set_stride(static_cast<int>(v)); }},
      {"seed", [&](double v) { o.set_seed(static_cast<uint32_t>(v)); }},
      {"width", [&](double v) { o.mutable_rig()->set_width(static_cast<int>(v)); }},
      {"height", [&](double v) { o.mutable_rig()->set_height(static_cast<int>(v)); }},
      {"focal", [&](double v) { o.mutable_rig()->set_focal_px(v); }},
      {"baseline", [&](double v) { o.mutable_rig()->set_baseline_m(v); }},
  };
  for (const auto& [name, set] : numbers) {
    if (Status s = cli.OverrideNumber(name, set, /*non_negative=*/true); !s.ok()) {
      return Fail(s.message());
    }
  }
  Result<int> bench = cli.GetInt("bench");
  if (!bench.ok()) return Fail(bench.status().message());
  if (o.count() < 1 || o.stride() < 1 || o.start() < 0 || *bench < 0) {
    return Fail("count and stride must be ≥ 1; start and bench ≥ 0");
  }
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(o).c_str());
    return 0;
  }
  const std::string out = o.out_dir().empty() ? "sim-" + o.world() : o.out_dir();
  const std::string sheet = o.sheet().empty() ? out + "/contact_sheet.png" : o.sheet();
  if (o.world() == "street") return RunStreet(o, out, sheet, *bench);
  if (o.world() == "office") return RunOffice(o, out, sheet);
  return Fail("unknown world \"" + o.world() + "\" (expected \"street\" or \"office\")");
}
