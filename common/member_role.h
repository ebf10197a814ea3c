// A session member's role as people and option files spell it: "mapper", "pose-only", "viewer",
// "robot".
// One table for the client's --role, the server's messages and the viewer's member list.
#pragma once

#include <string>

#include "common/status.h"
#include "proto/session.pb.h"

namespace paintbrush {

// The role's spelling; "role N" for a value outside the roles.
std::string RoleName(proto::MemberRole role);
// The role `name` spells; INVALID_ARGUMENT for any other word.
Result<proto::MemberRole> RoleFromName(const std::string& name);

}  // namespace paintbrush
