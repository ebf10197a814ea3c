#include "common/frame_codec.h"

#include <cmath>
#include <cstring>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgcodecs.hpp>

namespace paintbrush {
namespace {

std::string SizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

// What a PNG or JPEG header states, read without decoding.
struct ImageHeader {
  int width = 0, height = 0;
  bool png = false;
  int png_bit_depth = 0;    // bits per channel
  int png_colour_type = 0;  // 0 grey, 2 RGB, 3 palette, 4 grey + alpha, 6 RGBA
};

// The header of PNG or JPEG bytes; nullopt when the bytes are neither or the header is cut short
// (a PNG's first chunk must be its IHDR).
std::optional<ImageHeader> ReadImageHeader(const std::string& b) {
  const auto byte = [&](size_t i) { return static_cast<unsigned>(static_cast<uint8_t>(b[i])); };
  if (b.size() >= 26 && b.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0) {
    if (b.compare(12, 4, "IHDR") != 0) return std::nullopt;
    const auto be32 = [&](size_t i) {
      return (byte(i) << 24) | (byte(i + 1) << 16) | (byte(i + 2) << 8) | byte(i + 3);
    };
    ImageHeader h;
    h.width = static_cast<int>(be32(16) & 0x7fffffff);
    h.height = static_cast<int>(be32(20) & 0x7fffffff);
    h.png = true;
    h.png_bit_depth = static_cast<int>(byte(24));
    h.png_colour_type = static_cast<int>(byte(25));
    return h;
  }
  if (b.size() >= 4 && byte(0) == 0xff && byte(1) == 0xd8) {
    size_t i = 2;
    while (i + 9 < b.size()) {
      if (byte(i) != 0xff) return std::nullopt;
      const unsigned marker = byte(i + 1);
      const size_t length = (byte(i + 2) << 8) | byte(i + 3);
      // Start of frame (baseline, extended, progressive, lossless ...), not DHT/JPG/DAC.
      if (marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc) {
        ImageHeader h;
        h.width = static_cast<int>((byte(i + 7) << 8) | byte(i + 8));
        h.height = static_cast<int>((byte(i + 5) << 8) | byte(i + 6));
        return h;
      }
      i += 2 + length;
    }
  }
  return std::nullopt;
}

// UNKNOWN_ENCODING for a PNG whose pixels are not of the kind `expected_type` needs (16-bit grey
// for CV_16UC1, at most 8 bits a channel for CV_8UC3): decoding it would cost more than the image.
Status CheckPngKind(const ImageHeader& h, int expected_type, const char* what) {
  if (!h.png) return Status::Ok();
  const std::string stated = std::to_string(h.png_bit_depth) + "-bit PNG of colour type " +
                             std::to_string(h.png_colour_type);
  if (expected_type == CV_16UC1 && !(h.png_colour_type == 0 && h.png_bit_depth == 16)) {
    return {StatusCode::kUnknownEncoding,
            std::string(what) + " is a " + stated + "; expected a 16-bit grey PNG"};
  }
  if (expected_type == CV_8UC3 && h.png_bit_depth > 8) {
    return {StatusCode::kUnknownEncoding,
            std::string(what) + " is a " + stated + "; expected at most 8 bits a channel"};
  }
  return Status::Ok();
}

// Decodes an image and checks its size and type; never throws. The header's size and kind are
// checked first, so that a small payload cannot make the server allocate a huge image.
Result<cv::Mat> DecodeImage(const std::string& bytes, int flags, int expected_type,
                            const PinholeCamera& cam, const char* what) {
  const auto stated = ReadImageHeader(bytes);
  if (!stated) {
    return Status(StatusCode::kUnparsablePayload, std::string(what) + " bytes (" +
                                                      std::to_string(bytes.size()) +
                                                      ") have no PNG or JPEG header");
  }
  if (stated->width != cam.width || stated->height != cam.height) {
    return Status(StatusCode::kInvalidFrameSize,
                  std::string(what) + " is " + SizeText(stated->width, stated->height) +
                      " but the intrinsics say " + SizeText(cam.width, cam.height));
  }
  if (Status s = CheckPngKind(*stated, expected_type, what); !s.ok()) return s;
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(
        cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())),
        flags);
  } catch (const cv::Exception& e) {
    return Status(StatusCode::kUnparsablePayload,
                  std::string(what) + " does not decode: " + e.what());
  }
  if (decoded.empty()) {
    return Status(StatusCode::kUnparsablePayload, std::string(what) + " bytes (" +
                                                      std::to_string(bytes.size()) +
                                                      ") do not decode as the stated encoding");
  }
  if (decoded.type() != expected_type) {
    return Status(StatusCode::kUnknownEncoding,
                  std::string(what) + " decodes to an unexpected pixel type (depth " +
                      std::to_string(decoded.depth()) + ", " + std::to_string(decoded.channels()) +
                      " channels)");
  }
  if (decoded.cols != cam.width || decoded.rows != cam.height) {
    return Status(StatusCode::kInvalidFrameSize,
                  std::string(what) + " is " + SizeText(decoded.cols, decoded.rows) +
                      " but the intrinsics say " + SizeText(cam.width, cam.height));
  }
  return decoded;
}

Status RawSizeCheck(const std::string& bytes, size_t bytes_per_pixel, const PinholeCamera& cam,
                    const char* what) {
  const size_t expected = static_cast<size_t>(cam.width) * cam.height * bytes_per_pixel;
  if (bytes.size() != expected) {
    return {StatusCode::kInvalidFrameSize,
            std::string(what) + " has " + std::to_string(bytes.size()) + " bytes but " +
                SizeText(cam.width, cam.height) + " needs " + std::to_string(expected)};
  }
  return Status::Ok();
}

std::string MatBytes(const cv::Mat& m) {
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  return std::string(reinterpret_cast<const char*>(c.data), c.total() * c.elemSize());
}

Result<cv::Mat> DecodeDepth(const proto::DepthFrame& message, const PinholeCamera& cam) {
  const double scale = message.depth_scale_m() == 0.0 ? 0.001 : message.depth_scale_m();
  if (!(std::isfinite(scale) && scale > 0.0 && scale <= 1.0)) {
    return Status(StatusCode::kUnknownEncoding,
                  "depth_scale_m " + std::to_string(scale) + " is outside (0, 1]");
  }
  cv::Mat raw16;
  switch (message.depth_encoding()) {
    case proto::DEPTH_UINT16_RAW: {
      if (Status s = RawSizeCheck(message.depth(), 2, cam, "depth"); !s.ok()) return s;
      raw16 = cv::Mat(cam.height, cam.width, CV_16UC1);
      std::memcpy(raw16.data, message.depth().data(), message.depth().size());
      break;
    }
    case proto::DEPTH_UINT16_PNG: {
      Result<cv::Mat> decoded =
          DecodeImage(message.depth(), cv::IMREAD_UNCHANGED, CV_16UC1, cam, "depth PNG");
      if (!decoded.ok()) return decoded.status();
      raw16 = std::move(decoded).value();
      break;
    }
    case proto::DEPTH_FLOAT32_RAW: {
      if (Status s = RawSizeCheck(message.depth(), 4, cam, "depth"); !s.ok()) return s;
      cv::Mat depth(cam.height, cam.width, CV_32FC1);
      std::memcpy(depth.data, message.depth().data(), message.depth().size());
      cv::patchNaNs(depth, 0.0);
      depth.setTo(0.0f, (depth < 0.0f) | (depth > 1e4f));  // also removes +/-inf
      return depth;
    }
    default:
      return Status(StatusCode::kUnknownEncoding,
                    "depth encoding " + std::to_string(message.depth_encoding()) +
                        " is not one of DEPTH_UINT16_RAW, DEPTH_UINT16_PNG, DEPTH_FLOAT32_RAW");
  }
  cv::Mat depth;
  raw16.convertTo(depth, CV_32FC1, scale);
  return depth;
}

Result<cv::Mat> DecodeColour(const proto::DepthFrame& message, const PinholeCamera& cam) {
  switch (message.colour_encoding()) {
    case proto::COLOUR_NONE:
      if (!message.colour().empty()) {
        return Status(StatusCode::kUnknownEncoding, "colour bytes present but COLOUR_NONE stated");
      }
      return cv::Mat();
    case proto::COLOUR_BGR8_RAW: {
      if (Status s = RawSizeCheck(message.colour(), 3, cam, "colour"); !s.ok()) return s;
      cv::Mat colour(cam.height, cam.width, CV_8UC3);
      std::memcpy(colour.data, message.colour().data(), message.colour().size());
      return colour;
    }
    case proto::COLOUR_JPEG:
    case proto::COLOUR_PNG:
      return DecodeImage(message.colour(), cv::IMREAD_COLOR, CV_8UC3, cam, "colour image");
    default:
      return Status(StatusCode::kUnknownEncoding,
                    "colour encoding " + std::to_string(message.colour_encoding()) + " is unknown");
  }
}

}  // namespace

Result<PinholeCamera> CameraFromProto(const proto::CameraIntrinsics& in) {
  PinholeCamera cam{in.width(), in.height(), in.fx(), in.fy(), in.cx(), in.cy()};
  if (Status s = ValidateCamera(cam); !s.ok()) return s;
  return cam;
}

proto::CameraIntrinsics CameraToProto(const PinholeCamera& cam) {
  proto::CameraIntrinsics out;
  out.set_width(cam.width);
  out.set_height(cam.height);
  out.set_fx(cam.fx);
  out.set_fy(cam.fy);
  out.set_cx(cam.cx);
  out.set_cy(cam.cy);
  return out;
}

Result<Eigen::Isometry3d> PoseFromProto(const proto::RigidTransform& pose) {
  return RigidFromRowMajor(pose.matrix_row_major().data(), pose.matrix_row_major_size());
}

proto::RigidTransform PoseToProto(const Eigen::Isometry3d& T) {
  double values[12];
  RigidToRowMajor(T, values);
  proto::RigidTransform out;
  for (double v : values) out.add_matrix_row_major(v);
  return out;
}

cv::Mat QuantiseDepth(const cv::Mat& depth_m, double scale_m) {
  CV_Assert(depth_m.type() == CV_32FC1 && scale_m > 0);
  cv::Mat depth = depth_m.clone();
  cv::patchNaNs(depth, 0.0);
  // Negative values saturate to 0; values that would round beyond the uint16 range become 0 too.
  depth.setTo(0.0f, depth >= 65535.5 * scale_m);
  cv::Mat raw16;
  depth.convertTo(raw16, CV_16UC1, 1.0 / scale_m);
  return raw16;
}

proto::DepthFrame FrameToProto(const RgbdFrame& frame, const FrameEncoding& encoding) {
  proto::DepthFrame out;
  out.set_frame_index(frame.frame_index);
  out.set_stamp_ns(frame.stamp_ns);
  *out.mutable_intrinsics() = CameraToProto(frame.camera);
  *out.mutable_t_w_c() = PoseToProto(frame.T_W_C);
  out.set_depth_scale_m(encoding.depth_scale_m);
  const cv::Mat raw16 = QuantiseDepth(frame.depth_m, encoding.depth_scale_m);
  if (encoding.depth_png) {
    std::vector<uint8_t> png;
    cv::imencode(".png", raw16, png, {cv::IMWRITE_PNG_COMPRESSION, 1});
    out.set_depth_encoding(proto::DEPTH_UINT16_PNG);
    out.set_depth(std::string(png.begin(), png.end()));
  } else {
    out.set_depth_encoding(proto::DEPTH_UINT16_RAW);
    out.set_depth(MatBytes(raw16));
  }
  if (frame.colour_bgr.empty()) {
    out.set_colour_encoding(proto::COLOUR_NONE);
  } else if (encoding.colour_jpeg) {
    std::vector<uint8_t> jpeg;
    cv::imencode(".jpg", frame.colour_bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, encoding.jpeg_quality});
    out.set_colour_encoding(proto::COLOUR_JPEG);
    out.set_colour(std::string(jpeg.begin(), jpeg.end()));
  } else {
    out.set_colour_encoding(proto::COLOUR_BGR8_RAW);
    out.set_colour(MatBytes(frame.colour_bgr));
  }
  return out;
}

Result<RgbdFrame> FrameFromProto(const proto::DepthFrame& message, const DecodeLimits& limits) {
  RgbdFrame frame;
  frame.frame_index = message.frame_index();
  frame.stamp_ns = message.stamp_ns();
  Result<PinholeCamera> cam = CameraFromProto(message.intrinsics());
  if (!cam.ok()) return cam.status();
  if (static_cast<int64_t>(cam->width) * cam->height > limits.max_pixels) {
    return Status(StatusCode::kInvalidFrameSize, "frame of " + SizeText(cam->width, cam->height) +
                                                     " is larger than the decoding limit of " +
                                                     std::to_string(limits.max_pixels) + " pixels");
  }
  frame.camera = *cam;
  Result<Eigen::Isometry3d> pose = PoseFromProto(message.t_w_c());
  if (!pose.ok()) return pose.status();
  frame.T_W_C = *pose;
  Result<cv::Mat> depth = DecodeDepth(message, frame.camera);
  if (!depth.ok()) return depth.status();
  frame.depth_m = std::move(depth).value();
  Result<cv::Mat> colour = DecodeColour(message, frame.camera);
  if (!colour.ok()) return colour.status();
  frame.colour_bgr = std::move(colour).value();
  if (Status s = ValidateFrame(frame); !s.ok()) return s;
  return frame;
}

Status EncodeViewImages(const cv::Mat& shaded_bgr, const cv::Mat& depth_m,
                        proto::ImageEncoding encoding, proto::RaycastView* view) {
  view->set_encoding(encoding);
  if (encoding == proto::IMAGE_RAW) {
    view->set_colour(MatBytes(shaded_bgr));
    view->set_depth(MatBytes(depth_m));
    return Status::Ok();
  }
  std::vector<uint8_t> colour, depth;
  const bool colour_ok =
      encoding == proto::IMAGE_JPEG
          ? cv::imencode(".jpg", shaded_bgr, colour, {cv::IMWRITE_JPEG_QUALITY, 90})
          : cv::imencode(".png", shaded_bgr, colour, {cv::IMWRITE_PNG_COMPRESSION, 1});
  cv::Mat depth_mm;
  depth_m.convertTo(depth_mm, CV_16UC1, 1000.0);
  const bool depth_ok = cv::imencode(".png", depth_mm, depth, {cv::IMWRITE_PNG_COMPRESSION, 1});
  if (!colour_ok || !depth_ok) return {StatusCode::kInternal, "view image encoding failed"};
  view->set_colour(std::string(colour.begin(), colour.end()));
  view->set_depth(std::string(depth.begin(), depth.end()));
  return Status::Ok();
}

Result<ViewImages> DecodeViewImages(const proto::RaycastView& view) {
  Result<PinholeCamera> cam = CameraFromProto(view.intrinsics());
  if (!cam.ok()) return cam.status();
  ViewImages images;
  if (view.encoding() == proto::IMAGE_RAW) {
    if (Status s = RawSizeCheck(view.colour(), 3, *cam, "view colour"); !s.ok()) return s;
    if (Status s = RawSizeCheck(view.depth(), 4, *cam, "view depth"); !s.ok()) return s;
    images.shaded_bgr = cv::Mat(cam->height, cam->width, CV_8UC3);
    std::memcpy(images.shaded_bgr.data, view.colour().data(), view.colour().size());
    images.depth_m = cv::Mat(cam->height, cam->width, CV_32FC1);
    std::memcpy(images.depth_m.data, view.depth().data(), view.depth().size());
    return images;
  }
  Result<cv::Mat> colour =
      DecodeImage(view.colour(), cv::IMREAD_COLOR, CV_8UC3, *cam, "view colour");
  if (!colour.ok()) return colour.status();
  Result<cv::Mat> depth_mm =
      DecodeImage(view.depth(), cv::IMREAD_UNCHANGED, CV_16UC1, *cam, "view depth");
  if (!depth_mm.ok()) return depth_mm.status();
  images.shaded_bgr = std::move(colour).value();
  depth_mm->convertTo(images.depth_m, CV_32FC1, 0.001);
  return images;
}

}  // namespace paintbrush
