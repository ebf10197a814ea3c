// MapServer's sessions: members and their roles, joins, leaves and vanished clients, what each
// role may send, and who owns a client id and a session (the DDS participant bound to it, the
// session token).
#include <algorithm>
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
  bool mapper, pose_only, viewer, robot;
};
constexpr Permission kPermissions[] = {
    // what, mapper, pose-only, viewer, robot
    {"frames", true, false, false, false},         // Action::kFrame
    {"strokes", true, false, false, false},        // Action::kStroke
    {"stroke labels", true, false, false, false},  // Action::kLabel
    // The mode and the class names are the whole map's: only a mapper changes them.
    {"semantic modes", true, false, false, false},  // Action::kMode
    {"class renames", true, false, false, false},   // Action::kRename
    {"view settings", true, true, true, true},      // Action::kView
    {"view requests", true, true, true, true},      // Action::kViewRequest
    {"keyframes", false, true, false, false},       // Action::kKeyframe
    {"detections", true, false, false, true},       // Action::kDetections
    {"object queries", true, true, true, true},     // Action::kObjectQuery
};
static_assert(std::size(kPermissions) == 10, "one permission row per MapServer::Action");

bool Allows(const Permission& p, proto::MemberRole role) {
  switch (role) {
    case proto::MEMBER_ROLE_MAPPER:
      return p.mapper;
    case proto::MEMBER_ROLE_POSE_ONLY:
      return p.pose_only;
    case proto::MEMBER_ROLE_VIEWER:
      return p.viewer;
    case proto::MEMBER_ROLE_ROBOT:
      return p.robot;
    default:
      return false;
  }
}

// Ends the message of an impersonation refusal, which IsImpersonation recognises.
constexpr char kImpersonation[] = " (impersonation)";

std::string ShortId(const std::string& writer) { return writer.substr(0, 12); }

}  // namespace

bool MapServer::IsImpersonation(const Status& status) {
  const std::string& m = status.message();
  const size_t n = sizeof(kImpersonation) - 1;
  return status.code() == StatusCode::kPermissionDenied && m.size() >= n &&
         m.compare(m.size() - n, n, kImpersonation) == 0;
}

Status MapServer::RefuseImpersonationLocked(const ClientKey& who, const std::string& writer) {
  ++impersonations_refused_;
  return {StatusCode::kPermissionDenied, "client id '" + who.client_id +
                                             "' belongs to another DDS participant, not " +
                                             ShortId(writer) + kImpersonation};
}

Status MapServer::CheckWriter(const ClientKey& who, const std::string& writer) {
  if (writer.empty()) return Status::Ok();
  if (Status s = CheckIds(who, writer); !s.ok()) return s;
  std::lock_guard lock(clients_mutex_);
  auto binding = bindings_.find(who.client_id);
  if (binding == bindings_.end()) {
    // Bound by sending only where CheckClient makes an implicit member (a session nobody holds),
    // or for a member whose binding was lost; anyone else is refused by CheckClient.
    auto session = sessions_.find(who.session_id);
    if (session == sessions_.end() || session->second.empty()) {
      bindings_[who.client_id] = Binding{writer, true};
    } else if (auto member = session->second.find(who.client_id); member != session->second.end()) {
      bindings_[who.client_id] = Binding{writer, member->second.implicit};
    }
    return Status::Ok();
  }
  if (binding->second.writer == writer) return Status::Ok();
  return RefuseImpersonationLocked(who, writer);
}

bool MapServer::PresentAnywhereLocked(const std::string& client_id) const {
  for (const auto& [session_id, members] : sessions_) {
    auto it = members.find(client_id);
    if (it != members.end() && it->second.present) return true;
  }
  return false;
}

void MapServer::DropClientLocked(const std::string& client_id) {
  for (auto& [session_id, members] : sessions_) {
    auto it = members.find(client_id);
    if (it != members.end() && it->second.implicit) members.erase(it);
  }
  FreeClientResourcesLocked(client_id);
  client_semantics_.erase(client_id);
  bindings_.erase(client_id);
}

void MapServer::DisplaceImplicitMembersLocked(const std::string& session_id,
                                              const std::string& writer) {
  std::vector<std::string> squatters;
  for (const auto& [client_id, member] : sessions_[session_id]) {
    auto binding = bindings_.find(client_id);
    if (member.implicit && binding != bindings_.end() && binding->second.writer != writer) {
      squatters.push_back(client_id);
    }
  }
  for (const std::string& client_id : squatters) {
    DropClientLocked(client_id);
    ++implicit_displaced_;
  }
}

Status MapServer::AdmitJoinLocked(const ClientKey& who, const proto::Membership& membership,
                                  const std::string& writer) {
  // The session: the join that creates it sets the token; later ones must bring it.
  const auto& members = sessions_[who.session_id];
  const bool joined = std::any_of(members.begin(), members.end(),
                                  [](const auto& entry) { return !entry.second.implicit; });
  auto token = session_tokens_.find(who.session_id);
  const bool has_token = token != session_tokens_.end() && !membership.session_token().empty() &&
                         token->second == membership.session_token();
  if (joined && token != session_tokens_.end() && !has_token) {
    ++joins_refused_token_;
    ++errors_[StatusCode::kPermissionDenied];
    return {StatusCode::kPermissionDenied,
            "session '" + who.session_id + "' is closed: a join needs its session token"};
  }
  // The client id: a binding made by sending gives way; one made by a join moves only to a
  // restarted client (its member away, or the session token shown).
  auto binding = bindings_.find(who.client_id);
  if (binding != bindings_.end() && binding->second.writer != writer) {
    if (!binding->second.implicit && PresentAnywhereLocked(who.client_id) && !has_token) {
      return RefuseImpersonationLocked(who, writer);
    }
    if (binding->second.implicit) DropClientLocked(who.client_id);
  }
  if (!joined) {
    DisplaceImplicitMembersLocked(who.session_id, writer);
    if (membership.session_token().empty()) {
      session_tokens_.erase(who.session_id);
    } else {
      session_tokens_[who.session_id] = membership.session_token();
    }
  }
  bindings_[who.client_id] = Binding{writer, false};
  return Status::Ok();
}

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
    case proto::Command::kQuery:
      return Action::kObjectQuery;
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

Status MapServer::ApplyMembership(const ClientKey& who, const proto::Membership& membership,
                                  const std::string& writer) {
  if (Status s = CheckIds(who); !s.ok()) return s;
  const std::shared_lock change(journaled_changes_mutex_);
  Status result = ChangeMembership(who, membership, writer);
  if (result.ok()) result = Refuse(JournalMembership(who, membership, result));
  return result;
}

Status MapServer::ChangeMembership(const ClientKey& who, const proto::Membership& membership,
                                   const std::string& writer) {
  std::lock_guard lock(clients_mutex_);
  if (auto binding = bindings_.find(who.client_id); !writer.empty() && membership.leave() &&
                                                    binding != bindings_.end() &&
                                                    binding->second.writer != writer) {
    return RefuseImpersonationLocked(who, writer);
  }
  std::map<std::string, Member>& members = sessions_[who.session_id];
  if (membership.leave()) {
    if (members.erase(who.client_id) == 0) {
      ++errors_[StatusCode::kNotFound];
      return {StatusCode::kNotFound,
              "client '" + who.client_id + "' is no member of session '" + who.session_id + "'"};
    }
    FreeClientResourcesLocked(who.client_id);
    client_semantics_.erase(who.client_id);  // a leave drops the view settings too
    if (!PresentAnywhereLocked(who.client_id)) bindings_.erase(who.client_id);
    if (members.empty()) session_tokens_.erase(who.session_id);
    return {StatusCode::kOk, "left session '" + who.session_id + "'"};
  }
  const proto::MemberRole role = membership.role();
  if (role == proto::MEMBER_ROLE_UNSPECIFIED || !proto::MemberRole_IsValid(role)) {
    ++errors_[StatusCode::kInvalidArgument];
    return {StatusCode::kInvalidArgument,
            "a join needs a role (mapper, pose-only or viewer), not " + std::to_string(role)};
  }
  if (!writer.empty()) {
    if (Status s = AdmitJoinLocked(who, membership, writer); !s.ok()) return s;
  }
  clients_seen_.emplace(who.session_id, who.client_id);
  auto [it, first] = members.try_emplace(who.client_id);
  Member& member = it->second;
  const bool rejoin = !first && !member.implicit;
  member.role = role;
  member.max_kbps = std::max(0.0, membership.max_kbps());  // mesh blocks' limited stream
  member.follow = membership.follow();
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
  if (auto it = bindings_.find(client_id); it != bindings_.end() && it->second.implicit) {
    bindings_.erase(it);
  }
}

void MapServer::FillMemberStats(proto::ServerStats* stats) const {
  std::lock_guard lock(clients_mutex_);
  stats->set_impersonations_refused(impersonations_refused_);
  stats->set_joins_refused_token(joins_refused_token_);
  stats->set_implicit_members_displaced(implicit_displaced_);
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
      if (auto it = bindings_.find(client_id); it != bindings_.end()) {
        info->set_writer(it->second.writer);
      }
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
