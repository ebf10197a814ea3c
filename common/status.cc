#include "common/status.h"

#include <iterator>
#include <utility>

#include "proto/status.pb.h"

namespace paintbrush {
namespace {

// Every StatusCode beside its proto twin.
constexpr std::pair<StatusCode, proto::StatusCode> kProtoCodes[] = {
    {StatusCode::kOk, proto::OK},
    {StatusCode::kMalformedEnvelope, proto::MALFORMED_ENVELOPE},
    {StatusCode::kUnparsablePayload, proto::UNPARSABLE_PAYLOAD},
    {StatusCode::kInvalidFrameSize, proto::INVALID_FRAME_SIZE},
    {StatusCode::kInvalidPose, proto::INVALID_POSE},
    {StatusCode::kUnknownEncoding, proto::UNKNOWN_ENCODING},
    {StatusCode::kClientIdMismatch, proto::CLIENT_ID_MISMATCH},
    {StatusCode::kRateLimited, proto::RATE_LIMITED},
    {StatusCode::kInternal, proto::INTERNAL},
    {StatusCode::kInvalidArgument, proto::INVALID_ARGUMENT},
    {StatusCode::kNotFound, proto::NOT_FOUND},
    {StatusCode::kTimeout, proto::TIMEOUT},
    {StatusCode::kUnavailable, proto::UNAVAILABLE},
    {StatusCode::kPermissionDenied, proto::PERMISSION_DENIED},
};

constexpr bool SameValues() {
  for (const auto& [code, proto_code] : kProtoCodes) {
    if (static_cast<int>(code) != static_cast<int>(proto_code)) return false;
  }
  return true;
}

static_assert(SameValues(), "a StatusCode differs from its proto::StatusCode twin");
// The proto values are 0..StatusCode_MAX without gaps, so a count check finds a new one.
static_assert(std::size(kProtoCodes) == proto::StatusCode_ARRAYSIZE,
              "proto::StatusCode and StatusCode differ in size: add the new value to both");

}  // namespace

const char* StatusCodeName(StatusCode code) {
  const int value = static_cast<int>(code);
  if (!proto::StatusCode_IsValid(value)) return "UNKNOWN";
  return proto::StatusCode_Name(static_cast<proto::StatusCode>(value)).c_str();
}

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(StatusCodeName(code_)) + ": " + message_;
}

}  // namespace paintbrush
