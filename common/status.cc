#include "common/status.h"

namespace paintbrush {

const char* StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return "OK";
    case StatusCode::kMalformedEnvelope:
      return "MALFORMED_ENVELOPE";
    case StatusCode::kUnparsablePayload:
      return "UNPARSABLE_PAYLOAD";
    case StatusCode::kInvalidFrameSize:
      return "INVALID_FRAME_SIZE";
    case StatusCode::kInvalidPose:
      return "INVALID_POSE";
    case StatusCode::kUnknownEncoding:
      return "UNKNOWN_ENCODING";
    case StatusCode::kClientIdMismatch:
      return "CLIENT_ID_MISMATCH";
    case StatusCode::kRateLimited:
      return "RATE_LIMITED";
    case StatusCode::kInternal:
      return "INTERNAL";
    case StatusCode::kInvalidArgument:
      return "INVALID_ARGUMENT";
    case StatusCode::kNotFound:
      return "NOT_FOUND";
    case StatusCode::kTimeout:
      return "TIMEOUT";
    case StatusCode::kUnavailable:
      return "UNAVAILABLE";
  }
  return "UNKNOWN";
}

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(StatusCodeName(code_)) + ": " + message_;
}

}  // namespace paintbrush
