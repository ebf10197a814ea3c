// Conversions at the network edge between wire messages (proto/) and in-memory types, with the
// validation that keeps bad client data out of the map. Thread safe (pure functions).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"
#include "common/rgbd_frame.h"
#include "common/status.h"
#include "proto/frame.pb.h"
#include "proto/geometry.pb.h"
#include "proto/view.pb.h"

namespace paintbrush {

Result<PinholeCamera> CameraFromProto(const proto::CameraIntrinsics& intrinsics);
proto::CameraIntrinsics CameraToProto(const PinholeCamera& camera);
Result<Eigen::Isometry3d> PoseFromProto(const proto::RigidTransform& pose);
proto::RigidTransform PoseToProto(const Eigen::Isometry3d& T);

// How a frame is put on the wire.
struct FrameEncoding {
  bool depth_png = true;    // 16-bit PNG in depth_scale_m units; false: raw uint16
  bool colour_jpeg = true;  // JPEG; false: raw BGR
  int jpeg_quality = 90;
  double depth_scale_m = 0.001;
};

// Depth in metres (CV_32FC1, 0/NaN/negative = invalid) as CV_16UC1 units of scale_m, rounded to
// the nearest unit; values beyond the uint16 range become 0 (invalid). The one quantisation of
// depth on the wire and on disk, so that a recorded frame replays to the same bytes.
cv::Mat QuantiseDepth(const cv::Mat& depth_m, double scale_m);

// Encodes a frame (depth quantised by QuantiseDepth).
proto::DepthFrame FrameToProto(const RgbdFrame& frame, const FrameEncoding& encoding);

// What decoding a frame may cost: a frame of more pixels is refused before any image is decoded.
struct DecodeLimits {
  int64_t max_pixels = int64_t{8192} * 8192;
};

// Decodes and validates a frame: UNKNOWN_ENCODING for an unspecified or unknown encoding (or a
// PNG of the wrong kind: depth must be 16-bit grey, colour at most 8 bits a channel),
// UNPARSABLE_PAYLOAD for image bytes that do not decode, INVALID_FRAME_SIZE when sizes disagree
// with the intrinsics or the frame is larger than `limits`, INVALID_POSE for a pose that is not a
// finite rigid transform. Image headers are read and checked before anything is decoded.
Result<RgbdFrame> FrameFromProto(const proto::DepthFrame& message, const DecodeLimits& limits = {});

// View images on the wire (colour BGR8, depth in metres with 0 = no surface).
Status EncodeViewImages(const cv::Mat& shaded_bgr, const cv::Mat& depth_m,
                        proto::ImageEncoding encoding, proto::RaycastView* view);
struct ViewImages {
  cv::Mat shaded_bgr;  // CV_8UC3
  cv::Mat depth_m;     // CV_32FC1, 0 = no surface
};
Result<ViewImages> DecodeViewImages(const proto::RaycastView& view);

}  // namespace paintbrush
