#include "client/datasets/stereo_calibration.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace paintbrush::client {
namespace {

namespace fs = std::filesystem;

constexpr const char* kFormat = "paintbrush.stereo_rig";
constexpr int kVersion = 1;

std::string SizeText(cv::Size size) {
  return std::to_string(size.width) + "x" + std::to_string(size.height);
}

std::string FileName(const std::string& path) { return fs::path(path).filename().string(); }

Result<cv::Mat> ReadGrey(const std::string& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    return Status(StatusCode::kNotFound, "missing calibration image " + path);
  }
  cv::Mat image;
  try {
    image = cv::imread(path, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kInvalidArgument, "cannot decode " + path + ": " + e.what());
  }
  if (image.empty()) return Status(StatusCode::kInvalidArgument, "cannot decode image " + path);
  return image;
}

bool AllFinite(const cv::Mat& m) { return !m.empty() && cv::checkRange(m); }

// The rectified camera, baseline and maps from the rectification matrices (shared by
// calibration and loading, so both give the same maps bit for bit).
Status CompleteRig(StereoRig* rig) {
  const cv::Mat& P1 = rig->P1;
  const cv::Mat& P2 = rig->P2;
  if (std::abs(P2.at<double>(1, 3)) > std::abs(P2.at<double>(0, 3))) {
    return Status(StatusCode::kInvalidArgument,
                  "the cameras are stacked vertically (rectified T = " +
                      std::to_string(P2.at<double>(1, 3) / P2.at<double>(1, 1)) +
                      " along y); Paintbrush needs a horizontal left-right rig");
  }
  rig->rectified.width = rig->image_size.width;
  rig->rectified.height = rig->image_size.height;
  rig->rectified.fx = P1.at<double>(0, 0);
  rig->rectified.fy = P1.at<double>(1, 1);
  rig->rectified.cx = P1.at<double>(0, 2);
  rig->rectified.cy = P1.at<double>(1, 2);
  if (Status s = ValidateCamera(rig->rectified); !s.ok()) {
    return Status(StatusCode::kInvalidArgument, "rectified camera: " + s.message());
  }
  rig->baseline = -P2.at<double>(0, 3) / P2.at<double>(0, 0);
  if (!(rig->baseline > 0)) {
    return Status(StatusCode::kInvalidArgument,
                  "the right camera is to the left of the left camera (baseline " +
                      std::to_string(rig->baseline) +
                      "): swap the left and right images of every pair");
  }
  try {
    cv::initUndistortRectifyMap(rig->K1, rig->D1, rig->R1, rig->P1, rig->image_size, CV_32FC1,
                                rig->map1x, rig->map1y);
    cv::initUndistortRectifyMap(rig->K2, rig->D2, rig->R2, rig->P2, rig->image_size, CV_32FC1,
                                rig->map2x, rig->map2y);
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kInternal, std::string("initUndistortRectifyMap: ") + e.what());
  }
  return Status::Ok();
}

// The board's inner corners in both images of every pair (pairs without the board in both are
// listed in the summary); fills rig->image_size from the first image.
Status DetectBoards(const std::vector<std::pair<std::string, std::string>>& pairs, cv::Size board,
                    const StereoCalibrationOptions& options, StereoRig* rig,
                    std::vector<std::vector<cv::Point2f>>* corners1,
                    std::vector<std::vector<cv::Point2f>>* corners2) {
  StereoCalibrationSummary& summary = rig->summary;
  for (const auto& [left_path, right_path] : pairs) {
    Result<cv::Mat> left = ReadGrey(left_path);
    if (!left.ok()) return left.status();
    Result<cv::Mat> right = ReadGrey(right_path);
    if (!right.ok()) return right.status();
    if (rig->image_size.empty()) rig->image_size = left->size();
    for (const auto& [image, path] : {std::pair{&*left, &left_path}, {&*right, &right_path}}) {
      if (image->size() != rig->image_size) {
        return Status(StatusCode::kInvalidFrameSize,
                      "calibration image " + *path + " is " + SizeText(image->size()) +
                          ", the first is " + SizeText(rig->image_size));
      }
    }
    std::vector<cv::Point2f> found1 =
        FindChessboardCorners(*left, board, options.subpixel_half_window);
    std::vector<cv::Point2f> found2 =
        FindChessboardCorners(*right, board, options.subpixel_half_window);
    if (found1.empty() || found2.empty()) {
      const char* where = found1.empty() && found2.empty() ? "either image"
                          : found1.empty()                 ? "the left image"
                                                           : "the right image";
      summary.skipped.push_back(FileName(left_path) + " + " + FileName(right_path) + ": no " +
                                SizeText(board) + " board in " + where);
      continue;
    }
    // The corner grid looks the same turned by 180°, so findChessboardCorners may start from
    // opposite corners in the two images of a pair: make both start alike.
    const cv::Point2f direction1 = found1.back() - found1.front();
    const cv::Point2f direction2 = found2.back() - found2.front();
    if (direction1.dot(direction2) < 0) std::reverse(found2.begin(), found2.end());
    corners1->push_back(std::move(found1));
    corners2->push_back(std::move(found2));
  }
  return Status::Ok();
}

// INVALID_ARGUMENT saying how many pairs show the board, with the first reasons for skipping.
Status TooFewPairs(const StereoCalibrationSummary& summary, cv::Size board,
                   const StereoCalibrationOptions& options) {
  std::string message =
      "only " + std::to_string(summary.pairs_used) + " of " + std::to_string(summary.pairs_given) +
      " pairs show the " + SizeText(board) + " board (inner corners) in both images, " +
      std::to_string(options.min_pairs) + " are needed; check the board size and add pairs";
  for (size_t i = 0; i < summary.skipped.size() && i < 5; ++i) {
    message += (i == 0 ? ". Skipped: " : "; ") + summary.skipped[i];
  }
  if (summary.skipped.size() > 5) message += "; …";
  return Status(StatusCode::kInvalidArgument, message);
}

// Each camera alone, then both cameras and their relative pose together from the single-camera
// estimates, then the rectification; INTERNAL when OpenCV fails or diverges.
Status CalibrateAndRectify(const std::vector<std::vector<cv::Point2f>>& corners1,
                           const std::vector<std::vector<cv::Point2f>>& corners2, cv::Size board,
                           double square, const StereoCalibrationOptions& options, StereoRig* rig) {
  StereoRig& r = *rig;
  StereoCalibrationSummary& summary = r.summary;
  std::vector<cv::Point3f> board_points;
  for (int row = 0; row < board.height; ++row) {
    for (int col = 0; col < board.width; ++col) {
      board_points.emplace_back(static_cast<float>(col * square), static_cast<float>(row * square),
                                0.0f);
    }
  }
  const std::vector<std::vector<cv::Point3f>> object(corners1.size(), board_points);
  try {
    std::vector<cv::Mat> rvecs, tvecs;
    summary.rms_left_px =
        cv::calibrateCamera(object, corners1, r.image_size, r.K1, r.D1, rvecs, tvecs);
    summary.rms_right_px =
        cv::calibrateCamera(object, corners2, r.image_size, r.K2, r.D2, rvecs, tvecs);
    summary.rms_stereo_px = cv::stereoCalibrate(
        object, corners1, corners2, r.K1, r.D1, r.K2, r.D2, r.image_size, r.R, r.T, r.E, r.F,
        cv::CALIB_USE_INTRINSIC_GUESS,
        cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-6));
    cv::stereoRectify(r.K1, r.D1, r.K2, r.D2, r.image_size, r.R, r.T, r.R1, r.R2, r.P1, r.P2, r.Q,
                      cv::CALIB_ZERO_DISPARITY, options.rectify_alpha, r.image_size, &r.valid_roi1,
                      &r.valid_roi2);
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kInternal, std::string("OpenCV calibration failed: ") + e.what());
  }
  for (const cv::Mat* m : {&r.K1, &r.D1, &r.K2, &r.D2, &r.R, &r.T, &r.P1, &r.P2}) {
    if (!AllFinite(*m) || !std::isfinite(summary.rms_stereo_px)) {
      return Status(StatusCode::kInternal,
                    "calibration diverged (non-finite result); use pairs with the board at more "
                    "varied angles");
    }
  }
  return Status::Ok();
}

// Reads the rig's matrices from a calibration file, checking each one's shape and values: what
// is wrong with the first bad one, or empty. May throw cv::Exception.
std::string ReadMatrices(const cv::FileStorage& in, StereoRig* rig) {
  struct Field {
    const char* name;
    cv::Mat* mat;
    int rows, cols;  // cols 0: a distortion vector of 4, 5, 8, 12 or 14
  };
  for (const Field& f :
       {Field{"K1", &rig->K1, 3, 3}, Field{"D1", &rig->D1, 1, 0}, Field{"K2", &rig->K2, 3, 3},
        Field{"D2", &rig->D2, 1, 0}, Field{"R", &rig->R, 3, 3}, Field{"T", &rig->T, 3, 1},
        Field{"E", &rig->E, 3, 3}, Field{"F", &rig->F, 3, 3}, Field{"R1", &rig->R1, 3, 3},
        Field{"R2", &rig->R2, 3, 3}, Field{"P1", &rig->P1, 3, 4}, Field{"P2", &rig->P2, 3, 4},
        Field{"Q", &rig->Q, 4, 4}}) {
    const cv::FileNode node = in[f.name];
    if (node.empty()) return std::string("missing ") + f.name;
    node >> *f.mat;
    if (f.mat->empty() || f.mat->type() != CV_64FC1) {
      return std::string(f.name) + " is not a double matrix";
    }
    if (f.cols == 0) {
      const int n = static_cast<int>(f.mat->total());
      if ((f.mat->rows != 1 && f.mat->cols != 1) ||
          (n != 4 && n != 5 && n != 8 && n != 12 && n != 14)) {
        return std::string(f.name) + " must be a vector of 4, 5, 8, 12 or 14 coefficients";
      }
    } else if (f.mat->rows != f.rows || f.mat->cols != f.cols) {
      return std::string(f.name) + " must be " + std::to_string(f.rows) + "x" +
             std::to_string(f.cols) + ", is " + std::to_string(f.mat->rows) + "x" +
             std::to_string(f.mat->cols);
    }
    if (!AllFinite(*f.mat)) return std::string(f.name) + " has non-finite values";
  }
  return "";
}

}  // namespace

std::string StereoCalibrationOptions::Check() const {
  if (min_pairs < 1) return "min_pairs must be at least 1, is " + std::to_string(min_pairs);
  if (!(rectify_alpha >= 0 && rectify_alpha <= 1)) {
    return "rectify_alpha must be in [0, 1], is " + std::to_string(rectify_alpha);
  }
  if (subpixel_half_window < 0 || subpixel_half_window > 50) {
    return "subpixel_half_window must be in 0 (automatic)..50 pixels, is " +
           std::to_string(subpixel_half_window);
  }
  return "";
}

Result<std::vector<std::pair<std::string, std::string>>> ReadStereoImageList(
    const std::string& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    return Status(StatusCode::kNotFound, "image list not found: " + path);
  }
  std::vector<std::string> names;
  try {
    cv::FileStorage storage(path, cv::FileStorage::READ);
    if (!storage.isOpened()) {
      return Status(StatusCode::kInvalidArgument, "cannot parse image list " + path);
    }
    const cv::FileNode list = storage["imagelist"];
    if (list.empty() || list.type() != cv::FileNode::SEQ) {
      return Status(StatusCode::kInvalidArgument,
                    path + ": no <imagelist> sequence of image names");
    }
    for (cv::FileNodeIterator it = list.begin(); it != list.end(); ++it) {
      if (!(*it).isString()) {
        return Status(StatusCode::kInvalidArgument, path + ": <imagelist> holds a non-string");
      }
      names.push_back(static_cast<std::string>(*it));
    }
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kInvalidArgument,
                  "cannot parse image list " + path + ": " + e.what());
  }
  if (names.empty() || names.size() % 2 != 0) {
    return Status(StatusCode::kInvalidArgument,
                  path + ": <imagelist> must alternate left and right names, holds " +
                      std::to_string(names.size()) + " names");
  }
  const fs::path dir = fs::path(path).parent_path();
  std::vector<std::pair<std::string, std::string>> pairs;
  for (size_t i = 0; i < names.size(); i += 2) {
    auto resolve = [&](const std::string& name) {
      return fs::path(name).is_absolute() ? name : (dir / name).string();
    };
    pairs.emplace_back(resolve(names[i]), resolve(names[i + 1]));
  }
  return pairs;
}

std::vector<cv::Point2f> FindChessboardCorners(const cv::Mat& image, cv::Size board,
                                               int subpixel_half_window) {
  if (image.empty() || board.width < 2 || board.height < 2) return {};
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::Point2f> corners;
  try {
    const bool found = cv::findChessboardCorners(
        grey, board, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    if (!found || corners.size() != static_cast<size_t>(board.area())) return {};
    int half = subpixel_half_window;
    if (half <= 0) {
      float spacing = std::numeric_limits<float>::max();
      for (int row = 0; row < board.height; ++row) {
        for (int col = 0; col < board.width; ++col) {
          const cv::Point2f& corner = corners[row * board.width + col];
          if (col + 1 < board.width) {
            spacing = std::min(
                spacing,
                static_cast<float>(cv::norm(corners[row * board.width + col + 1] - corner)));
          }
          if (row + 1 < board.height) {
            spacing = std::min(
                spacing,
                static_cast<float>(cv::norm(corners[(row + 1) * board.width + col] - corner)));
          }
        }
      }
      half = std::clamp(static_cast<int>(spacing / 3), 2, 11);
    }
    cv::cornerSubPix(grey, corners, cv::Size(half, half), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.01));
  } catch (const cv::Exception&) {
    return {};
  }
  return corners;
}

Result<StereoRig> CalibrateStereo(const std::vector<std::pair<std::string, std::string>>& pairs,
                                  cv::Size board, double square,
                                  const StereoCalibrationOptions& options) {
  if (const std::string problem = options.Check(); !problem.empty()) {
    return Status(StatusCode::kInvalidArgument, "stereo calibration options: " + problem);
  }
  if (board.width < 2 || board.height < 2) {
    return Status(StatusCode::kInvalidArgument,
                  "board must have at least 2x2 inner corners, is " + SizeText(board));
  }
  if (!(square > 0) || !std::isfinite(square)) {
    return Status(StatusCode::kInvalidArgument,
                  "square size must be positive, is " + std::to_string(square));
  }

  StereoRig rig;
  StereoCalibrationSummary& summary = rig.summary;
  summary.pairs_given = static_cast<int>(pairs.size());
  std::vector<std::vector<cv::Point2f>> corners1, corners2;
  if (Status s = DetectBoards(pairs, board, options, &rig, &corners1, &corners2); !s.ok()) {
    return s;
  }
  summary.pairs_used = static_cast<int>(corners1.size());
  summary.pairs_skipped = static_cast<int>(summary.skipped.size());
  if (summary.pairs_used < options.min_pairs) return TooFewPairs(summary, board, options);
  if (Status s = CalibrateAndRectify(corners1, corners2, board, square, options, &rig); !s.ok()) {
    return s;
  }
  if (Status s = CompleteRig(&rig); !s.ok()) return s;
  return rig;
}

Result<RectifiedImages> Rectify(const StereoRig& rig, const cv::Mat& left, const cv::Mat& right) {
  if (left.empty() || right.empty()) {
    return Status(StatusCode::kInvalidArgument, "Rectify: empty image");
  }
  if (left.size() != rig.image_size || right.size() != rig.image_size) {
    return Status(StatusCode::kInvalidFrameSize, "Rectify: images are " + SizeText(left.size()) +
                                                     " and " + SizeText(right.size()) +
                                                     ", the rig was calibrated at " +
                                                     SizeText(rig.image_size));
  }
  if (rig.map1x.empty() || rig.map2x.empty()) {
    return Status(StatusCode::kInvalidArgument, "Rectify: the rig has no rectification maps");
  }
  RectifiedImages out;
  cv::remap(left, out.left, rig.map1x, rig.map1y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::remap(right, out.right, rig.map2x, rig.map2y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

std::vector<cv::Point2f> RectifyPoints(const StereoRig& rig, StereoSide side,
                                       const std::vector<cv::Point2f>& raw_points) {
  if (raw_points.empty()) return {};
  std::vector<cv::Point2f> rectified;
  const bool left = side == StereoSide::kLeft;
  cv::undistortPoints(raw_points, rectified, left ? rig.K1 : rig.K2, left ? rig.D1 : rig.D2,
                      left ? rig.R1 : rig.R2, left ? rig.P1 : rig.P2);
  return rectified;
}

Status SaveStereoRig(const StereoRig& rig, const std::string& path) {
  const std::string temp = path + ".tmp" + std::to_string(::getpid());
  try {
    cv::FileStorage out(temp, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
    if (!out.isOpened()) {
      return Status(StatusCode::kUnavailable, "cannot write stereo calibration " + temp);
    }
    out << "format" << kFormat << "version" << kVersion;
    out << "image_width" << rig.image_size.width << "image_height" << rig.image_size.height;
    out << "K1" << rig.K1 << "D1" << rig.D1 << "K2" << rig.K2 << "D2" << rig.D2;
    out << "R" << rig.R << "T" << rig.T << "E" << rig.E << "F" << rig.F;
    out << "R1" << rig.R1 << "R2" << rig.R2 << "P1" << rig.P1 << "P2" << rig.P2 << "Q" << rig.Q;
    out << "valid_roi1" << rig.valid_roi1 << "valid_roi2" << rig.valid_roi2;
    const StereoCalibrationSummary& s = rig.summary;
    out << "pairs_given" << s.pairs_given << "pairs_used" << s.pairs_used << "pairs_skipped"
        << s.pairs_skipped << "skipped" << s.skipped;
    out << "rms_left_px" << s.rms_left_px << "rms_right_px" << s.rms_right_px << "rms_stereo_px"
        << s.rms_stereo_px;
    out.release();
  } catch (const cv::Exception& e) {
    std::remove(temp.c_str());
    return Status(StatusCode::kUnavailable,
                  "cannot write stereo calibration " + path + ": " + e.what());
  }
  std::error_code error;
  fs::rename(temp, path, error);
  if (error) {
    std::remove(temp.c_str());
    return Status(StatusCode::kUnavailable,
                  "cannot write stereo calibration " + path + ": " + error.message());
  }
  return Status::Ok();
}

Result<StereoRig> LoadStereoRig(const std::string& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    return Status(StatusCode::kNotFound, "stereo calibration file not found: " + path);
  }
  auto bad = [&](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, path + ": " + what);
  };
  StereoRig rig;
  try {
    cv::FileStorage in(path, cv::FileStorage::READ);
    if (!in.isOpened()) return bad("cannot parse as an OpenCV YAML/XML file");
    if (!in["format"].isString() || static_cast<std::string>(in["format"]) != kFormat) {
      return bad(std::string("not a stereo calibration (expected format: ") + kFormat + ")");
    }
    if (!in["version"].isInt() || static_cast<int>(in["version"]) != kVersion) {
      return bad("unsupported version (this build reads version " + std::to_string(kVersion) + ")");
    }
    if (!in["image_width"].isInt() || !in["image_height"].isInt()) {
      return bad("missing image_width / image_height");
    }
    rig.image_size =
        cv::Size(static_cast<int>(in["image_width"]), static_cast<int>(in["image_height"]));
    if (rig.image_size.width <= 0 || rig.image_size.height <= 0 || rig.image_size.width > 8192 ||
        rig.image_size.height > 8192) {
      return bad("image size " + SizeText(rig.image_size) + " is not in 1..8192");
    }
    if (const std::string problem = ReadMatrices(in, &rig); !problem.empty()) return bad(problem);
    in["valid_roi1"] >> rig.valid_roi1;
    in["valid_roi2"] >> rig.valid_roi2;
    StereoCalibrationSummary& s = rig.summary;
    in["pairs_given"] >> s.pairs_given;
    in["pairs_used"] >> s.pairs_used;
    in["pairs_skipped"] >> s.pairs_skipped;
    in["skipped"] >> s.skipped;
    in["rms_left_px"] >> s.rms_left_px;
    in["rms_right_px"] >> s.rms_right_px;
    in["rms_stereo_px"] >> s.rms_stereo_px;
  } catch (const cv::Exception& e) {
    return bad(std::string("cannot parse: ") + e.what());
  }
  if (Status s = CompleteRig(&rig); !s.ok()) return bad(s.message());
  return rig;
}

}  // namespace paintbrush::client
