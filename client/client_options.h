// paintbrush-client options: built-in defaults (the values in deploy/client.pbtxt; the source kind
// from client/sources/source_registry.h) and checks.
#pragma once

#include "common/status.h"
#include "proto/client_options.pb.h"
#include "proto/session.pb.h"

namespace paintbrush::client {

proto::ClientOptions DefaultClientOptions();
// INVALID_ARGUMENT naming the field when a value is out of range.
Status ValidateClientOptions(const proto::ClientOptions& options);
// The member role a role option names ("mapper", "pose-only", "viewer"); INVALID_ARGUMENT else.
Result<proto::MemberRole> RoleFromName(const std::string& name);

}  // namespace paintbrush::client
