#include "client/datasets/middlebury.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "common/options.h"

namespace paintbrush::client {
namespace {

namespace fs = std::filesystem;

std::string SizeText(const cv::Mat& image) {
  return std::to_string(image.cols) + "x" + std::to_string(image.rows);
}

Result<cv::Mat> ReadImage(const std::string& path, int flags, const std::string& what) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    return Status(StatusCode::kNotFound, "missing " + what + " " + path);
  }
  cv::Mat image;
  try {
    image = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kInvalidArgument,
                  "cannot decode " + what + " " + path + ": " + e.what());
  }
  if (image.empty()) {
    return Status(StatusCode::kInvalidArgument, "cannot decode " + what + " " + path);
  }
  return image;
}

}  // namespace

const std::vector<MiddleburyPairFiles>& BuiltInMiddleburyPairs() {
  static const std::vector<MiddleburyPairFiles> kPairs = {
      {"tsukuba", "im3.png", "im4.png", "disp3.pgm", 16.0},
      {"venus", "im2.png", "im6.png", "disp2.pgm", 8.0},
  };
  return kPairs;
}

Result<StereoPair> ReadMiddleburyPair(const std::string& left, const std::string& right,
                                      const std::string& gt, double gt_scale) {
  if (!std::isfinite(gt_scale) || gt_scale <= 0) {
    return Status(StatusCode::kInvalidArgument,
                  "ground-truth scale must be positive and finite (disparity = value / scale), "
                  "got " +
                      std::to_string(gt_scale));
  }
  StereoPair pair;
  Result<cv::Mat> l = ReadImage(left, cv::IMREAD_COLOR, "left image");
  if (!l.ok()) return l.status();
  Result<cv::Mat> r = ReadImage(right, cv::IMREAD_COLOR, "right image");
  if (!r.ok()) return r.status();
  Result<cv::Mat> raw = ReadImage(gt, cv::IMREAD_UNCHANGED, "ground-truth disparity");
  if (!raw.ok()) return raw.status();
  pair.left = *l;
  pair.right = *r;
  if (pair.right.size() != pair.left.size()) {
    return Status(StatusCode::kInvalidFrameSize, "right image " + right + " is " +
                                                     SizeText(pair.right) + ", left image " + left +
                                                     " is " + SizeText(pair.left));
  }
  if (raw->size() != pair.left.size()) {
    return Status(StatusCode::kInvalidFrameSize, "ground-truth disparity " + gt + " is " +
                                                     SizeText(*raw) + ", left image " + left +
                                                     " is " + SizeText(pair.left));
  }
  if (raw->channels() != 1) {
    return Status(StatusCode::kInvalidArgument,
                  "ground-truth disparity " + gt + " has " + std::to_string(raw->channels()) +
                      " channels, expected a single-channel (grey) image");
  }
  const int depth = raw->depth();
  if (depth != CV_8U && depth != CV_16U && depth != CV_32F) {
    return Status(StatusCode::kInvalidArgument,
                  "ground-truth disparity " + gt + " must be 8-bit, 16-bit or float");
  }
  cv::Mat values;
  raw->convertTo(values, CV_32F);
  const bool zero_unknown = depth != CV_32F;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inverse_scale = static_cast<float>(1.0 / gt_scale);
  pair.disparity_gt.create(values.size(), CV_32FC1);
  for (int y = 0; y < values.rows; ++y) {
    const float* in = values.ptr<float>(y);
    float* out = pair.disparity_gt.ptr<float>(y);
    for (int x = 0; x < values.cols; ++x) {
      const bool unknown = !std::isfinite(in[x]) || (zero_unknown && in[x] == 0);
      out[x] = unknown ? nan : in[x] * inverse_scale;
    }
  }
  pair.name = fs::path(left).parent_path().filename().string();
  return pair;
}

Result<StereoPair> ReadMiddlebury(const std::string& name, const std::string& root) {
  const std::string dir_root = root.empty() ? DataPath("stereo/middlebury") : root;
  std::string known;
  for (const MiddleburyPairFiles& files : BuiltInMiddleburyPairs()) {
    if (files.name == name) {
      const fs::path dir = fs::path(dir_root) / files.name;
      Result<StereoPair> pair =
          ReadMiddleburyPair((dir / files.left).string(), (dir / files.right).string(),
                             (dir / files.gt).string(), files.gt_scale);
      if (pair.ok()) pair->name = files.name;
      return pair;
    }
    known += (known.empty() ? "" : ", ") + files.name;
  }
  return Status(StatusCode::kInvalidArgument,
                "unknown Middlebury pair '" + name + "'; known: " + known);
}

int CountKnownDisparities(const cv::Mat& disparity) {
  if (disparity.type() != CV_32FC1) return 0;
  int known = 0;
  for (int y = 0; y < disparity.rows; ++y) {
    const float* row = disparity.ptr<float>(y);
    for (int x = 0; x < disparity.cols; ++x) known += std::isfinite(row[x]);
  }
  return known;
}

}  // namespace paintbrush::client
