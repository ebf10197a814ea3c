// MapServer's sessions: members and their roles, joins, leaves and vanished clients, and what each
// role may send.
#include <iterator>
#include <string>

#include "common/frame_codec.h"
#include "common/member_role.h"
#include "server/map_server.h"

namespace paintbrush::server {
namespace {

// What each role may ask of the map: one row per action.
struct Permission {
  const char* what;  // for the refusal: "<what> are for ..."
  bool mapper, pose_only, viewer;
};
constexpr Permission kPermissions[] = {
    // what, mapper, pose-only, viewer
    {"frames", true, false, false},         // Action::kFrame
    {"strokes", true, false, false},        // Action::kStroke
    {"stroke labels", true, false, false},  // Action::kLabel
    {"semantic modes", true, true, false},  // Action::kMode
    {"class renames", true, true, false},   // Action::kRename
    {"view settings", true, true, true},    // Action::kView
    {"view requests", true, true, true},    // Action::kViewRequest
    {"keyframes", false, true, false},      // Action::kKeyframe
};
static_assert(std::size(kPermissions) == 8, "one permission row per MapServer::Action");

bool Allows(const Permission& p, proto::MemberRole role) {
  switch (role) {
    case proto::MEMBER_ROLE_MAPPER:
      return p.mapper;
    case proto::MEMBER_ROLE_POSE_ONLY:
      return p.pose_only;
    case proto::MEMBER_ROLE_VIEWER:
      return p.viewer;
    default:
      return false;
  }
}

}  // namespace

MapServer::Action MapServer::ActionOf(const proto::Command& command) {
  switch (command.command_case()) {
    case proto::Command::kStroke:
      return Action::kStroke;
    case proto::Command::kLabel:
      return Action::kLabel;
    case proto::Command::kMode:
      return Action::kMode;
    case proto::Command::kRename:
      return Action::kRename;
    case proto::Command::kKeyframe:
      return Action::kKeyframe;
    default:
      return Action::kView;  // a view command, or an empty one (refused as such)
  }
}

Status MapServer::CheckClient(const ClientKey& who) {
  if (Status s = CheckIds(who); !s.ok()) return s;
  std::lock_guard lock(clients_mutex_);
  std::map<std::string, Member>& members = sessions_[who.session_id];
  if (auto it = members.find(who.client_id); it != members.end()) {
    it->second.present = true;  // it is evidently there
    return Status::Ok();
  }
  if (members.empty()) {
    clients_seen_.emplace(who.session_id, who.client_id);
    Member& owner = members[who.client_id];
    owner.implicit = true;
    owner.joins = 1;
    return Status::Ok();
  }
  ++errors_[StatusCode::kClientIdMismatch];
  if (members.size() == 1) {
    return {StatusCode::kClientIdMismatch, "session '" + who.session_id + "' belongs to client '" +
                                               members.begin()->first + "', not '" + who.client_id +
                                               "'"};
  }
  return {StatusCode::kClientIdMismatch, "client '" + who.client_id + "' has not joined session '" +
                                             who.session_id + "' (" +
                                             std::to_string(members.size()) + " members)"};
}

Status MapServer::Permit(const ClientKey& who, Action action) {
  const Permission& permission = kPermissions[static_cast<size_t>(action)];
  std::lock_guard lock(clients_mutex_);
  auto session = sessions_.find(who.session_id);
  if (session == sessions_.end()) return Status::Ok();  // CheckClient binds first
  auto member = session->second.find(who.client_id);
  if (member == session->second.end() || Allows(permission, member->second.role)) {
    return Status::Ok();
  }
  ++member->second.refused_for_role;
  ++errors_[StatusCode::kPermissionDenied];
  return {StatusCode::kPermissionDenied, "client '" + who.client_id + "' is a " +
                                             RoleName(member->second.role) +
                                             " member of session '" + who.session_id +
                                             "': " + permission.what + " are not accepted from it"};
}

Status MapServer::ApplyMembership(const ClientKey& who, const proto::Membership& membership) {
  if (Status s = CheckIds(who); !s.ok()) return s;
  Status result = ChangeMembership(who, membership);
  if (result.ok()) result = Refuse(JournalMembership(who, membership, result));
  return result;
}

Status MapServer::ChangeMembership(const ClientKey& who, const proto::Membership& membership) {
  std::lock_guard lock(clients_mutex_);
  std::map<std::string, Member>& members = sessions_[who.session_id];
  if (membership.leave()) {
    if (members.erase(who.client_id) == 0) {
      ++errors_[StatusCode::kNotFound];
      return {StatusCode::kNotFound,
              "client '" + who.client_id + "' is no member of session '" + who.session_id + "'"};
    }
    FreeClientResourcesLocked(who.client_id);
    client_semantics_.erase(who.client_id);  // a leave drops the view settings too
    return {StatusCode::kOk, "left session '" + who.session_id + "'"};
  }
  const proto::MemberRole role = membership.role();
  if (role == proto::MEMBER_ROLE_UNSPECIFIED || !proto::MemberRole_IsValid(role)) {
    ++errors_[StatusCode::kInvalidArgument];
    return {StatusCode::kInvalidArgument,
            "a join needs a role (mapper, pose-only or viewer), not " + std::to_string(role)};
  }
  clients_seen_.emplace(who.session_id, who.client_id);
  auto [it, first] = members.try_emplace(who.client_id);
  Member& member = it->second;
  const bool rejoin = !first && !member.implicit;
  member.role = role;
  member.present = true;
  member.implicit = false;
  ++member.joins;
  return {StatusCode::kOk, std::string(rejoin ? "rejoined" : "joined") + " session '" +
                               who.session_id + "' as " + RoleName(role) +
                               (rejoin ? " (view settings kept)" : "") + ", " +
                               std::to_string(members.size()) + " members"};
}

void MapServer::MemberGone(const ClientKey& who) {
  std::lock_guard lock(clients_mutex_);
  auto session = sessions_.find(who.session_id);
  if (session == sessions_.end()) return;
  auto member = session->second.find(who.client_id);
  if (member == session->second.end() || member->second.implicit || !member->second.present) {
    return;
  }
  member->second.present = false;
  ++member->second.vanished;
  FreeClientResourcesLocked(who.client_id);
}

void MapServer::FreeClientResourcesLocked(const std::string& client_id) {
  if (auto it = client_semantics_.find(client_id); it != client_semantics_.end()) {
    it->second.strokes.clear();
    it->second.latest_stroke = 0;
    it->second.view.laser_points_W.clear();
  }
  buckets_.erase(client_id);
  command_buckets_.erase(client_id);
  view_buckets_.erase(client_id);
}

void MapServer::FillMemberStats(proto::ServerStats* stats) const {
  std::lock_guard lock(clients_mutex_);
  for (const auto& [session_id, members] : sessions_) {
    for (const auto& [client_id, member] : members) {
      proto::MemberInfo* info = stats->add_members();
      info->set_session_id(session_id);
      info->set_client_id(client_id);
      info->set_role(member.role);
      info->set_present(member.present);
      info->set_joins(member.joins);
      info->set_vanished(member.vanished);
      info->set_refused_for_role(member.refused_for_role);
      info->set_implicit(member.implicit);
      if (auto it = client_semantics_.find(client_id); it != client_semantics_.end()) {
        info->set_strokes_held(it->second.strokes.size());
        info->set_cursor_points(it->second.view.laser_points_W.size());
      }
      *info->mutable_t_w_o_applied() = PoseToProto(member.alignment.T_W_O_applied);
      for (const proto::AlignmentEstimate& e : member.alignment.history) {
        *info->add_alignment_history() = e;
      }
      info->set_alignments_accepted(member.alignment.accepted);
      info->set_alignments_rejected(member.alignment.rejected);
      if (member.T_W_C_latest) {
        *info->mutable_t_w_c_latest() = PoseToProto(*member.T_W_C_latest);
        *info->mutable_camera_latest() = CameraToProto(member.camera_latest);
      }
    }
  }
}

}  // namespace paintbrush::server
