#include "common/member_role.h"

#include <array>
#include <utility>

namespace paintbrush {
namespace {

constexpr std::array<std::pair<proto::MemberRole, const char*>, 4> kRoleNames = {{
    {proto::MEMBER_ROLE_MAPPER, "mapper"},
    {proto::MEMBER_ROLE_POSE_ONLY, "pose-only"},
    {proto::MEMBER_ROLE_VIEWER, "viewer"},
    {proto::MEMBER_ROLE_ROBOT, "robot"},
}};

}  // namespace

std::string RoleName(proto::MemberRole role) {
  for (const auto& [value, name] : kRoleNames) {
    if (value == role) return name;
  }
  return "role " + std::to_string(role);
}

Result<proto::MemberRole> RoleFromName(const std::string& name) {
  for (const auto& [value, spelling] : kRoleNames) {
    if (name == spelling) return value;
  }
  return Status(StatusCode::kInvalidArgument, "unknown role \"" + name + "\"");
}

}  // namespace paintbrush
