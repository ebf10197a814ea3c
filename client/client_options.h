// paintbrush-client options: built-in defaults (the values in deploy/client.pbtxt; the source kind
// from client/sources/source_registry.h) and checks.
#pragma once

#include "common/member_role.h"
#include "common/status.h"
#include "proto/client_options.pb.h"
#include "proto/session.pb.h"

namespace paintbrush::client {

proto::ClientOptions DefaultClientOptions();
// INVALID_ARGUMENT naming the field when a value is out of range.
Status ValidateClientOptions(const proto::ClientOptions& options);

}  // namespace paintbrush::client
