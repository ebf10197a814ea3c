// Status and Result<T>: how functions inside Paintbrush report errors a user can act on.
// Codes mirror proto::StatusCode (proto/status.proto) value for value, so the network edge converts
// them with a cast; common/status.cc checks that at compile time.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace paintbrush {

enum class StatusCode {
  kOk = 0,
  kMalformedEnvelope = 1,
  kUnparsablePayload = 2,
  kInvalidFrameSize = 3,
  kInvalidPose = 4,
  kUnknownEncoding = 5,
  kClientIdMismatch = 6,
  kRateLimited = 7,
  kInternal = 8,
  kInvalidArgument = 9,  // bad options, local API misuse, or a command that cannot apply as given
  kNotFound = 10,
  kTimeout = 11,
  kUnavailable = 12,
  kPermissionDenied = 13,  // the sender's role in its session does not allow the message
};

// Name of a code, e.g. "INVALID_POSE" (the proto enum name); "UNKNOWN" for a value outside it.
const char* StatusCodeName(StatusCode code);

class Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}
  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "INVALID_POSE: rotation is not orthonormal (|R^T R - I| = 0.2)".
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// A value or the Status saying why there is none.
template <typename T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}          // NOLINT: implicit by design
  Result(Status status) : status_(std::move(status)) {}  // NOLINT
  Result(StatusCode code, std::string message) : status_(code, std::move(message)) {}

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  T& value() & { return *value_; }
  const T& value() const& { return *value_; }
  T&& value() && { return std::move(*value_); }
  T* operator->() { return &*value_; }
  const T* operator->() const { return &*value_; }
  T& operator*() & { return *value_; }
  const T& operator*() const& { return *value_; }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace paintbrush
