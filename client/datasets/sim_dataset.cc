#include "client/datasets/sim_dataset.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/sim_proto.h"
#include "common/frame_codec.h"

namespace paintbrush::client::sim {
namespace {

namespace fs = std::filesystem;
constexpr double kDepthScaleM = 0.001;

std::string FrameFile(const char* kind, uint64_t index) {
  char name[64];
  std::snprintf(name, sizeof(name), "%s/%06llu.png", kind, static_cast<unsigned long long>(index));
  return name;
}

Result<cv::Mat> ReadImage(const std::string& dir, const std::string& file, int flags, int type,
                          const PinholeCamera& camera) {
  if (file.empty()) return Status(StatusCode::kInvalidArgument, "manifest names no file");
  const std::string path = dir + "/" + file;
  if (!fs::exists(path)) return Status(StatusCode::kNotFound, "missing image " + path);
  cv::Mat image = cv::imread(path, flags);
  if (image.empty()) return Status(StatusCode::kInvalidArgument, "cannot decode " + path);
  if (image.type() != type || image.cols != camera.width || image.rows != camera.height) {
    return Status(StatusCode::kInvalidArgument, path + ": unexpected size or type for a " +
                                                    std::to_string(camera.width) + "x" +
                                                    std::to_string(camera.height) + " dataset");
  }
  return image;
}

}  // namespace

cv::Mat QuantiseDepthMm(const cv::Mat& depth_m) {
  cv::Mat out;
  QuantiseDepth(depth_m, kDepthScaleM).convertTo(out, CV_32FC1, kDepthScaleM);
  return out;
}

Result<std::unique_ptr<SimDatasetWriter>> SimDatasetWriter::Open(
    const std::string& dir, const std::string& world_name, uint32_t seed, const World& world,
    const PinholeCamera& camera, double baseline_m, double rate_hz) {
  if (Status s = CreateDatasetFolder(
          dir, {"left", "right", "ir_left", "ir_right", "depth", "class", "mask"});
      !s.ok()) {
    return s;
  }
  auto writer = std::unique_ptr<SimDatasetWriter>(new SimDatasetWriter());
  writer->dir_ = dir;
  proto::SimDatasetManifest& m = writer->manifest_;
  m.set_world(world_name);
  m.set_seed(seed);
  *m.mutable_camera() = CameraToProto(camera);
  m.set_baseline_m(baseline_m);
  m.set_rate_hz(rate_hz);
  m.set_depth_scale_m(kDepthScaleM);
  ExportClasses(world, m.mutable_classes());
  ExportObjects(world, m.mutable_objects());
  return writer;
}

Status SimDatasetWriter::Add(const SimFrame& frame) {
  proto::SimFrameRecord* r = manifest_.add_frames();
  r->set_index(frame.index);
  r->set_stamp_ns(frame.stamp_ns);
  *r->mutable_t_w_c() = PoseToProto(frame.T_W_C);
  const cv::Mat depth_mm = QuantiseDepth(frame.depth_m, kDepthScaleM);
  const struct {
    const char* kind;
    const cv::Mat* image;
    std::string* name;
  } files[] = {
      {"left", &frame.left_bgr, r->mutable_left()},
      {"right", &frame.right_bgr, r->mutable_right()},
      {"ir_left", &frame.ir_left, r->mutable_ir_left()},
      {"ir_right", &frame.ir_right, r->mutable_ir_right()},
      {"depth", &depth_mm, r->mutable_depth()},
      {"class", &frame.class_id, r->mutable_class_id()},
      {"mask", &frame.hard_mask, r->mutable_hard_mask()},
  };
  for (const auto& f : files) {
    *f.name = FrameFile(f.kind, frame.index);
    if (!cv::imwrite(dir_ + "/" + *f.name, *f.image)) {
      return Status(StatusCode::kInternal, "cannot write " + dir_ + "/" + *f.name);
    }
  }
  const LaserTruth& l = frame.laser;
  proto::SimLaser* out = r->mutable_laser();
  out->set_on(l.on);
  out->set_hit(l.hit);
  out->set_stroke(l.stroke);
  out->set_target_object(l.target_object);
  PutVector(l.origin_W, out->mutable_origin_w());
  PutVector(l.point_W, out->mutable_point_w());
  out->set_class_id(l.class_id);
  out->set_object_id(l.object_id);
  PutVector(l.pixel[0], out->mutable_pixel_left());
  PutVector(l.pixel[1], out->mutable_pixel_right());
  out->set_visible_left(l.visible[0]);
  out->set_visible_right(l.visible[1]);
  return Status::Ok();
}

Status SimDatasetWriter::Finish() {
  return WriteTextAtomically(dir_ + "/manifest.pbtxt", manifest_);
}

Result<std::unique_ptr<SimDatasetReader>> SimDatasetReader::Open(const std::string& dir) {
  auto reader = std::unique_ptr<SimDatasetReader>(new SimDatasetReader());
  reader->dir_ = dir;
  const std::string path = dir + "/manifest.pbtxt";
  if (Status s = ReadManifest(dir, &reader->manifest_); !s.ok()) return s;
  Result<PinholeCamera> camera = CameraFromProto(reader->manifest_.camera());
  if (!camera.ok())
    return Status(StatusCode::kInvalidArgument, path + ": " + camera.status().message());
  reader->camera_ = *camera;
  if (!(reader->manifest_.baseline_m() > 0)) {
    return Status(StatusCode::kInvalidArgument, path + ": baseline_m must be positive");
  }
  if (std::abs(reader->manifest_.depth_scale_m() - kDepthScaleM) > 1e-12) {
    return Status(StatusCode::kInvalidArgument, path + ": only depth_scale_m 0.001 is supported");
  }
  for (const proto::SimFrameRecord& r : reader->manifest_.frames()) {
    if (Result<Eigen::Isometry3d> pose = PoseFromProto(r.t_w_c()); !pose.ok()) {
      return Status(StatusCode::kInvalidArgument,
                    path + ": frame " + std::to_string(r.index()) + ": " + pose.status().message());
    }
  }
  return reader;
}

Result<SimFrame> SimDatasetReader::Frame(size_t i) const {
  if (i >= size()) {
    return Status(StatusCode::kNotFound, dir_ + ": no frame " + std::to_string(i) + " (of " +
                                             std::to_string(size()) + ")");
  }
  const proto::SimFrameRecord& r = manifest_.frames(static_cast<int>(i));
  SimFrame frame;
  frame.index = r.index();
  frame.stamp_ns = r.stamp_ns();
  frame.camera = camera_;
  frame.baseline_m = manifest_.baseline_m();
  frame.T_W_C = *PoseFromProto(r.t_w_c());
  struct Load {
    const std::string& file;
    int flags, type;
    cv::Mat* out;
  };
  cv::Mat depth_mm;
  const Load loads[] = {
      {r.left(), cv::IMREAD_COLOR, CV_8UC3, &frame.left_bgr},
      {r.right(), cv::IMREAD_COLOR, CV_8UC3, &frame.right_bgr},
      {r.ir_left(), cv::IMREAD_GRAYSCALE, CV_8UC1, &frame.ir_left},
      {r.ir_right(), cv::IMREAD_GRAYSCALE, CV_8UC1, &frame.ir_right},
      {r.depth(), cv::IMREAD_ANYDEPTH, CV_16UC1, &depth_mm},
      {r.class_id(), cv::IMREAD_GRAYSCALE, CV_8UC1, &frame.class_id},
      {r.hard_mask(), cv::IMREAD_GRAYSCALE, CV_8UC1, &frame.hard_mask},
  };
  for (const Load& load : loads) {
    Result<cv::Mat> image = ReadImage(dir_, load.file, load.flags, load.type, camera_);
    if (!image.ok()) return image.status();
    *load.out = *image;
  }
  depth_mm.convertTo(frame.depth_m, CV_32FC1, kDepthScaleM);
  const proto::SimLaser& l = r.laser();
  LaserTruth& laser = frame.laser;
  laser.on = l.on();
  laser.hit = l.hit();
  laser.stroke = l.stroke();
  laser.target_object = static_cast<uint16_t>(l.target_object());
  laser.class_id = static_cast<uint8_t>(l.class_id());
  laser.object_id = static_cast<uint16_t>(l.object_id());
  laser.visible[0] = l.visible_left();
  laser.visible[1] = l.visible_right();
  const std::string what = dir_ + ": frame " + std::to_string(frame.index) + " laser ";
  auto origin = GetVector<3>(l.origin_w(), what + "origin_w");
  auto point = GetVector<3>(l.point_w(), what + "point_w");
  auto left = GetVector<2>(l.pixel_left(), what + "pixel_left");
  auto right = GetVector<2>(l.pixel_right(), what + "pixel_right");
  for (const Status* s : {&origin.status(), &point.status(), &left.status(), &right.status()}) {
    if (!s->ok()) return *s;
  }
  laser.origin_W = *origin;
  laser.point_W = *point;
  laser.pixel[0] = *left;
  laser.pixel[1] = *right;
  return frame;
}

}  // namespace paintbrush::client::sim
