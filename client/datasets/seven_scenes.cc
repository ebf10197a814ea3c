#include "client/datasets/seven_scenes.h"

#include <Eigen/SVD>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <utility>

#include "common/geometry.h"

namespace paintbrush::client::datasets {
namespace {

namespace fs = std::filesystem;

constexpr uint16_t kInvalidFar = 65535;

bool IsFile(const std::string& path) {
  std::error_code error;
  return fs::is_regular_file(path, error);
}

std::string Join(const std::string& dir, const std::string& name) {
  return (fs::path(dir) / name).string();
}

// All whitespace-separated numbers of a text file; INVALID_ARGUMENT naming the file for a token
// that is not a number. `code` is the status code for bad content.
Result<std::vector<double>> ReadNumbers(const std::string& path, StatusCode code) {
  std::ifstream in(path);
  if (!in) return Status(StatusCode::kNotFound, "cannot read " + path);
  std::vector<double> values;
  std::string token;
  while (in >> token) {
    char* end = nullptr;
    const double value = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') {
      return Status(code, path + ": '" + token + "' is not a number");
    }
    values.push_back(value);
  }
  return values;
}

Result<Eigen::Isometry3d> ReadPose(const std::string& path) {
  Result<std::vector<double>> numbers = ReadNumbers(path, StatusCode::kInvalidPose);
  if (!numbers.ok()) return numbers.status();
  const std::vector<double>& v = *numbers;
  if (v.size() != 16) {
    return Status(StatusCode::kInvalidPose, path + ": expected 16 numbers (4x4 row-major " +
                                                "camera-to-world), read " +
                                                std::to_string(v.size()));
  }
  if (std::abs(v[12]) > 1e-6 || std::abs(v[13]) > 1e-6 || std::abs(v[14]) > 1e-6 ||
      std::abs(v[15] - 1.0) > 1e-6) {
    return Status(StatusCode::kInvalidPose, path + ": last row must be 0 0 0 1");
  }
  Result<Eigen::Isometry3d> pose = RigidFromRowMajor(v.data(), 12);
  if (!pose.ok()) return Status(StatusCode::kInvalidPose, path + ": " + pose.status().message());
  // The files hold 8–9 significant digits; project onto the nearest rotation so that downstream
  // code sees an exact rigid transform.
  Eigen::Isometry3d T_W_C = *pose;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(T_W_C.linear(),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  T_W_C.linear() = svd.matrixU() * svd.matrixV().transpose();
  return T_W_C;
}

Result<cv::Mat> ReadDepthMetres(const std::string& path) {
  if (!IsFile(path)) return Status(StatusCode::kNotFound, "missing depth image " + path);
  const cv::Mat raw = cv::imread(path, cv::IMREAD_ANYDEPTH);
  if (raw.empty()) return Status(StatusCode::kInvalidArgument, "cannot decode depth image " + path);
  if (raw.type() != CV_16UC1) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": depth must be 16-bit single-channel PNG (millimetres)");
  }
  cv::Mat depth(raw.size(), CV_32FC1);
  for (int v = 0; v < raw.rows; ++v) {
    const uint16_t* in = raw.ptr<uint16_t>(v);
    float* out = depth.ptr<float>(v);
    for (int u = 0; u < raw.cols; ++u) {
      out[u] = (in[u] == 0 || in[u] == kInvalidFar) ? 0.0f : static_cast<float>(in[u]) / 1000.0f;
    }
  }
  return depth;
}

std::string SizeText(int width, int height) {
  return std::to_string(width) + "x" + std::to_string(height);
}

}  // namespace

SevenScenesReader::SevenScenesReader(std::string dir, PinholeCamera camera,
                                     std::vector<FrameFiles> frames)
    : dir_(std::move(dir)), camera_(camera), frames_(std::move(frames)) {}

Result<PinholeCamera> SevenScenesReader::ReadIntrinsics(const std::string& dir, int width,
                                                        int height) {
  const std::string path = Join(dir, "camera-intrinsics.txt");
  if (!IsFile(path)) return Status(StatusCode::kNotFound, "missing intrinsics file " + path);
  Result<std::vector<double>> numbers = ReadNumbers(path, StatusCode::kInvalidArgument);
  if (!numbers.ok()) return numbers.status();
  const std::vector<double>& k = *numbers;
  if (k.size() != 9) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": expected a 3x3 matrix (9 numbers), read " + std::to_string(k.size()));
  }
  if (std::abs(k[1]) > 1e-9 || std::abs(k[3]) > 1e-9 || std::abs(k[6]) > 1e-9 ||
      std::abs(k[7]) > 1e-9 || std::abs(k[8] - 1.0) > 1e-9) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": expected [fx 0 cx; 0 fy cy; 0 0 1] (no skew)");
  }
  PinholeCamera camera;
  camera.width = width;
  camera.height = height;
  camera.fx = k[0];
  camera.fy = k[4];
  camera.cx = k[2];
  camera.cy = k[5];
  if (Status s = ValidateCamera(camera); !s.ok()) {
    return Status(StatusCode::kInvalidArgument, path + ": " + s.message());
  }
  return camera;
}

Result<std::unique_ptr<SevenScenesReader>> SevenScenesReader::Open(const std::string& dir,
                                                                   uint64_t max_frames) {
  std::error_code error;
  if (!fs::is_directory(dir, error)) {
    return Status(StatusCode::kNotFound, "7-Scenes folder not found: " + dir);
  }
  // Frame number → the three files, from the names present.
  static const std::regex kName(R"(frame-(\d+)\.(color\.jpg|color\.png|depth\.png|pose\.txt))");
  struct Found {
    std::string digits;
    std::string colour, depth, pose;
  };
  std::map<uint64_t, Found> found;
  for (fs::directory_iterator it(dir, error), end; !error && it != end; it.increment(error)) {
    const std::string name = it->path().filename().string();
    std::smatch match;
    if (!std::regex_match(name, match, kName)) continue;
    Found& f = found[std::stoull(match[1].str())];
    f.digits = match[1].str();
    const std::string kind = match[2].str();
    const std::string path = it->path().string();
    if (kind == "color.jpg" || (kind == "color.png" && f.colour.empty())) f.colour = path;
    if (kind == "depth.png") f.depth = path;
    if (kind == "pose.txt") f.pose = path;
  }
  if (error)
    return Status(StatusCode::kNotFound,
                  "cannot list 7-Scenes folder " + dir + ": " + error.message());
  if (found.empty()) {
    return Status(StatusCode::kNotFound,
                  "no frame-NNNNNN.{color.jpg,depth.png,pose.txt} files in 7-Scenes folder " + dir);
  }

  std::vector<FrameFiles> frames;
  for (const auto& [number, f] : found) {
    const std::string stem = Join(dir, "frame-" + f.digits);
    if (f.colour.empty())
      return Status(StatusCode::kNotFound, "missing colour image " + stem + ".color.jpg");
    if (f.depth.empty())
      return Status(StatusCode::kNotFound, "missing depth image " + stem + ".depth.png");
    if (f.pose.empty())
      return Status(StatusCode::kNotFound, "missing pose file " + stem + ".pose.txt");
    frames.push_back({number, f.colour, f.depth, f.pose});
    if (max_frames != 0 && frames.size() == max_frames) break;
  }

  Result<cv::Mat> first_depth = ReadDepthMetres(frames.front().depth);
  if (!first_depth.ok()) return first_depth.status();
  Result<PinholeCamera> camera = ReadIntrinsics(dir, first_depth->cols, first_depth->rows);
  if (!camera.ok()) return camera.status();
  return std::unique_ptr<SevenScenesReader>(new SevenScenesReader(dir, *camera, std::move(frames)));
}

Result<RgbdFrame> SevenScenesReader::ReadFrameFiles(const FrameFiles& files, const std::string& dir,
                                                    const PinholeCamera* expected_camera) {
  RgbdFrame frame;
  Result<cv::Mat> depth = ReadDepthMetres(files.depth);
  if (!depth.ok()) return depth.status();
  frame.depth_m = *depth;
  if (expected_camera != nullptr) {
    frame.camera = *expected_camera;
  } else {
    Result<PinholeCamera> camera = ReadIntrinsics(dir, frame.depth_m.cols, frame.depth_m.rows);
    if (!camera.ok()) return camera.status();
    frame.camera = *camera;
  }
  if (frame.depth_m.cols != frame.camera.width || frame.depth_m.rows != frame.camera.height) {
    return Status(StatusCode::kInvalidFrameSize,
                  files.depth + ": depth is " + SizeText(frame.depth_m.cols, frame.depth_m.rows) +
                      ", the sequence is " + SizeText(frame.camera.width, frame.camera.height));
  }

  if (!IsFile(files.colour))
    return Status(StatusCode::kNotFound, "missing colour image " + files.colour);
  frame.colour_bgr = cv::imread(files.colour, cv::IMREAD_COLOR);
  if (frame.colour_bgr.empty()) {
    return Status(StatusCode::kInvalidArgument, "cannot decode colour image " + files.colour);
  }
  if (frame.colour_bgr.size() != frame.depth_m.size()) {
    return Status(StatusCode::kInvalidFrameSize,
                  files.colour + ": colour is " +
                      SizeText(frame.colour_bgr.cols, frame.colour_bgr.rows) + ", depth is " +
                      SizeText(frame.depth_m.cols, frame.depth_m.rows));
  }

  if (!IsFile(files.pose)) return Status(StatusCode::kNotFound, "missing pose file " + files.pose);
  Result<Eigen::Isometry3d> pose = ReadPose(files.pose);
  if (!pose.ok()) return pose.status();
  frame.T_W_C = *pose;
  return frame;
}

Result<RgbdFrame> SevenScenesReader::ReadFrame(const std::string& dir, uint64_t file_number) {
  std::error_code error;
  if (!fs::is_directory(dir, error)) {
    return Status(StatusCode::kNotFound, "7-Scenes folder not found: " + dir);
  }
  char digits[32];
  std::snprintf(digits, sizeof(digits), "%06llu", static_cast<unsigned long long>(file_number));
  const std::string stem = Join(dir, std::string("frame-") + digits);
  FrameFiles files{file_number, stem + ".color.jpg", stem + ".depth.png", stem + ".pose.txt"};
  if (!IsFile(files.colour) && IsFile(stem + ".color.png")) files.colour = stem + ".color.png";
  Result<RgbdFrame> frame = ReadFrameFiles(files, dir, nullptr);
  if (!frame.ok()) return frame.status();
  frame->frame_index = file_number;
  frame->stamp_ns =
      static_cast<int64_t>(file_number * 1'000'000'000ull / static_cast<uint64_t>(kRateHz));
  return frame;
}

Result<RgbdFrame> SevenScenesReader::Frame(size_t i) const {
  if (i >= frames_.size()) {
    return Status(StatusCode::kNotFound, "7-Scenes folder " + dir_ + " has " +
                                             std::to_string(frames_.size()) + " frames, not " +
                                             std::to_string(i + 1));
  }
  Result<RgbdFrame> frame = ReadFrameFiles(frames_[i], dir_, &camera_);
  if (!frame.ok()) return frame.status();
  frame->frame_index = i;
  frame->stamp_ns = static_cast<int64_t>(i * 1'000'000'000ull / static_cast<uint64_t>(kRateHz));
  return frame;
}

Result<RgbdFrame> SevenScenesReader::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound, "7-Scenes folder " + dir_ + ": no frames left");
  }
  return Frame(next_++);
}

}  // namespace paintbrush::client::datasets
