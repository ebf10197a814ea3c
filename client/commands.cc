#include "client/commands.h"

#include <cctype>
#include <sstream>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "common/frame_codec.h"

namespace paintbrush::client {
namespace {

std::vector<std::string> Words(std::string_view text) {
  std::vector<std::string> words;
  std::string word;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c)) || c == ',') {
      if (!word.empty()) words.push_back(std::move(word));
      word.clear();
      if (c == ',') words.emplace_back(",");
    } else {
      word += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
  }
  if (!word.empty()) words.push_back(std::move(word));
  return words;
}

std::string Join(const std::vector<std::string>& words, size_t from, size_t to) {
  std::string out;
  for (size_t i = from; i < to; ++i) out += (out.empty() ? "" : " ") + words[i];
  return out;
}

Status NotUnderstood(std::string_view text, const std::string& why) {
  return {StatusCode::kInvalidArgument, "command \"" + std::string(text) + "\": " + why};
}

// A mode as text commands and logs spell it: its proto name in lower case, '-' for '_'.
std::string ModeWord(proto::SemanticMode mode) {
  std::string word = proto::SemanticMode_Name(mode);
  for (char& c : word) c = c == '_' ? '-' : static_cast<char>(std::tolower(c));
  return word;
}

// The command switching to the mode a word names ("train", "always-on").
Result<proto::Command> Mode(std::string_view text, const std::string& word) {
  std::string name = word;
  for (char& c : name) c = c == '-' ? '_' : static_cast<char>(std::toupper(c));
  proto::SemanticMode mode = proto::SEMANTIC_MODE_UNSPECIFIED;
  if (!proto::SemanticMode_Parse(name, &mode) || mode == proto::SEMANTIC_MODE_UNSPECIFIED) {
    return NotUnderstood(text, "unknown mode \"" + word + "\" (annotate, train, test, always-on)");
  }
  proto::Command c;
  c.mutable_mode()->set_mode(mode);
  return c;
}

// "from A to B" at w[i..i+3]: a depth-to-brightness range in metres.
Status DepthRange(std::string_view text, const std::vector<std::string>& w, size_t i,
                  proto::SetView* view) {
  if (i == w.size()) return Status::Ok();
  if (i + 4 != w.size() || w[i] != "from" || w[i + 2] != "to") {
    return NotUnderstood(text, "a depth range is \"from NEAR to FAR\" (metres)");
  }
  try {
    view->set_near_m(std::stof(w[i + 1]));
    view->set_far_m(std::stof(w[i + 3]));
  } catch (const std::exception&) {
    return NotUnderstood(text, "\"" + w[i + 1] + "\" or \"" + w[i + 3] + "\" is not a number");
  }
  return Status::Ok();
}

// "show depth [from NEAR to FAR]": depth to brightness for low vision.
Result<proto::Command> DepthView(std::string_view text, const std::vector<std::string>& w) {
  proto::Command command;
  command.mutable_view()->set_content(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  if (Status s = DepthRange(text, w, 2, command.mutable_view()); !s.ok()) return s;
  return command;
}

// "highlight NAME[, NAME | and NAME ...] [with depth [from NEAR to FAR]]", or "highlight what i
// point at" / "highlight pointed" (interactive: the class under the laser dot).
Result<proto::Command> Highlight(std::string_view text, const std::vector<std::string>& w) {
  proto::Command command;
  proto::SetView* view = command.mutable_view();
  view->set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  size_t end = w.size();
  for (size_t i = 1; i + 1 < w.size(); ++i) {
    if (w[i] == "with" && w[i + 1] == "depth") {
      view->set_content(proto::VIEW_CONTENT_HIGHLIGHT_DEPTH);
      if (Status s = DepthRange(text, w, i + 2, view); !s.ok()) return s;
      end = i;
      break;
    }
  }
  const std::string what = Join(w, 1, end);
  if (what == "pointed" || what == "what i point at") {
    view->set_highlight_at_laser(true);
    return command;
  }
  size_t start = 1;
  for (size_t i = 1; i <= end; ++i) {
    if (i == end || w[i] == "," || w[i] == "and") {
      if (i > start) view->add_highlight_classes(Join(w, start, i));
      start = i + 1;
    }
  }
  if (view->highlight_classes().empty()) return NotUnderstood(text, "highlight which class?");
  return command;
}

// "... [to|of] MEMBER" at w[i..]: the member a query is about (empty: the sender).
Result<std::string> QueryMember(std::string_view text, const std::vector<std::string>& w, size_t i,
                                const char* preposition) {
  if (i == w.size()) return std::string();
  if (i + 2 != w.size() || w[i] != preposition) {
    return NotUnderstood(text, std::string("name the member as \"") + preposition + " MEMBER\"");
  }
  return w[i + 1];
}

// "nearest CLASS [to MEMBER]": the layer's object of CLASS nearest to the member.
Result<proto::Command> NearestQuery(std::string_view text, const std::vector<std::string>& w) {
  size_t end = 1;
  while (end < w.size() && w[end] != "to") ++end;
  if (end == 1) return NotUnderstood(text, "nearest which class? (nearest CLASS [to MEMBER])");
  Result<std::string> member = QueryMember(text, w, end, "to");
  if (!member.ok()) return member.status();
  proto::Command command;
  proto::NearestObject* nearest = command.mutable_query()->mutable_nearest();
  nearest->set_class_name(Join(w, 1, end));
  nearest->set_member(*member);
  return command;
}

// "objects [of class] CLASS within R [m|metres|meters] [of MEMBER]".
Result<proto::Command> WithinQuery(std::string_view text, const std::vector<std::string>& w) {
  size_t i = 1;
  if (i + 1 < w.size() && w[i] == "of" && w[i + 1] == "class") i += 2;
  size_t within = i;
  while (within < w.size() && w[within] != "within") ++within;
  if (within == i || within + 1 >= w.size()) {
    return NotUnderstood(text, "objects [of class] CLASS within R metres [of MEMBER]");
  }
  double radius = 0;
  try {
    size_t used = 0;
    radius = std::stod(w[within + 1], &used);
    if (used != w[within + 1].size()) throw std::invalid_argument("radius");
  } catch (const std::exception&) {
    return NotUnderstood(text, "\"" + w[within + 1] + "\" is not a distance in metres");
  }
  size_t next = within + 2;
  if (next < w.size() && (w[next] == "m" || w[next] == "metres" || w[next] == "meters")) ++next;
  Result<std::string> member = QueryMember(text, w, next, "of");
  if (!member.ok()) return member.status();
  proto::Command command;
  proto::ObjectsWithin* query = command.mutable_query()->mutable_within();
  query->set_class_name(Join(w, i, within));
  query->set_radius_m(radius);
  query->set_member(*member);
  return command;
}

}  // namespace

Result<proto::Command> ParseTextCommand(std::string_view text) {
  const std::vector<std::string> w = Words(text);
  if (w.empty()) return NotUnderstood(text, "nothing was said");
  proto::Command command;
  const std::string& verb = w[0];
  if (verb == "label" || (verb == "this" && w.size() > 1 && w[1] == "is")) {
    size_t i = verb == "label" ? 1 : 2;
    uint64_t stroke_id = 0;
    if (verb == "label" && i + 1 < w.size() && w[i] == "stroke") {
      try {
        size_t used = 0;
        stroke_id = std::stoull(w[i + 1], &used);
        if (used != w[i + 1].size() || stroke_id == 0) throw std::invalid_argument("id");
      } catch (const std::exception&) {
        return NotUnderstood(text, "\"" + w[i + 1] + "\" is not a stroke number");
      }
      i += 2;
    }
    if (i < w.size() && (w[i] == "as" || w[i] == "a" || w[i] == "an")) ++i;
    if (i < w.size() && (w[i] == "a" || w[i] == "an")) ++i;
    if (i >= w.size()) return NotUnderstood(text, "which class? (label NAME)");
    command.mutable_label()->set_stroke_id(stroke_id);
    command.mutable_label()->set_class_name(Join(w, i, w.size()));
    return command;
  }
  if (w.size() == 1 &&
      (verb == "annotate" || verb == "train" || verb == "test" || verb == "always-on")) {
    return Mode(text, verb);
  }
  if (w.size() == 2 && verb == "always" && w[1] == "on") return Mode(text, "always-on");
  if (verb == "mode") {
    if (w.size() != 2) return NotUnderstood(text, "mode takes one word");
    return Mode(text, w[1]);
  }
  if (verb == "highlight") return Highlight(text, w);
  if (verb == "show" && w.size() >= 2 && w[1] == "depth") return DepthView(text, w);
  if (verb == "show" && w.size() == 2) {
    if (w[1] == "labels" || w[1] == "classes") {
      command.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
      return command;
    }
    if (w[1] == "colour" || w[1] == "color" || w[1] == "colours" || w[1] == "colors") {
      command.mutable_view()->set_content(proto::VIEW_CONTENT_COLOUR);
      return command;
    }
    return NotUnderstood(text, "show labels or show colour");
  }
  if (verb == "rename") {
    size_t to = 0;
    for (size_t i = 2; i + 1 < w.size(); ++i) {
      if (w[i] == "to") to = i;
    }
    if (to == 0) return NotUnderstood(text, "rename OLD to NEW");
    command.mutable_rename()->set_from(Join(w, 1, to));
    command.mutable_rename()->set_to(Join(w, to + 1, w.size()));
    return command;
  }
  if (verb == "nearest") return NearestQuery(text, w);
  if (verb == "objects") return WithinQuery(text, w);
  return NotUnderstood(text, "unknown command \"" + verb +
                                 "\" (label, this is, annotate, train, test, always on, "
                                 "highlight, show, rename, nearest, objects)");
}

std::string DescribeCommand(const proto::Command& c) {
  std::ostringstream out;
  switch (c.command_case()) {
    case proto::Command::kStroke:
      out << "stroke " << c.stroke().stroke_id() << " (" << c.stroke().points_w_size() / 3
          << " points, " << c.stroke().gesture() << ")";
      break;
    case proto::Command::kLabel:
      out << "label "
          << (c.label().stroke_id() == 0 ? std::string("latest stroke")
                                         : "stroke " + std::to_string(c.label().stroke_id()))
          << " as " << c.label().class_name();
      break;
    case proto::Command::kMode:
      out << "mode " << ModeWord(c.mode().mode());
      break;
    case proto::Command::kView:
      out << "view " << proto::ViewContent_Name(c.view().content());
      if (c.view().highlight_at_laser()) out << " at the laser dot";
      for (const std::string& name : c.view().highlight_classes()) out << " " << name;
      break;
    case proto::Command::kRename:
      out << "rename " << c.rename().from() << " to " << c.rename().to();
      break;
    case proto::Command::kKeyframe:
      out << "keyframe " << c.keyframe().frame_index() << " (" << c.keyframe().points_c_size() / 3
          << " points, " << c.keyframe().reason() << ")";
      break;
    case proto::Command::kQuery:
      if (c.query().has_nearest()) {
        out << "nearest " << c.query().nearest().class_name();
        if (!c.query().nearest().member().empty()) out << " to " << c.query().nearest().member();
      } else {
        out << "objects of class " << c.query().within().class_name() << " within "
            << c.query().within().radius_m() << " m";
        if (!c.query().within().member().empty()) out << " of " << c.query().within().member();
      }
      break;
    case proto::Command::COMMAND_NOT_SET:
      out << "empty command";
      break;
  }
  return out.str();
}

proto::Command KeyframeCommand(const RgbdFrame& frame, uint64_t frame_index,
                               const std::string& reason, int step) {
  proto::Command command;
  proto::Keyframe* out = command.mutable_keyframe();
  out->set_frame_index(frame_index);
  out->set_reason(reason);
  *out->mutable_intrinsics() = CameraToProto(frame.camera);
  *out->mutable_t_o_c() = PoseToProto(frame.T_W_C);
  cv::Mat grey;
  if (!frame.colour_bgr.empty()) cv::cvtColor(frame.colour_bgr, grey, cv::COLOR_BGR2GRAY);
  std::string values;
  for (int v = step / 2; v < frame.depth_m.rows; v += step) {
    for (int u = step / 2; u < frame.depth_m.cols; u += step) {
      const float z = frame.depth_m.at<float>(v, u);
      if (!(z > 0.3f && z < 8.0f)) continue;
      const Eigen::Vector3d p = frame.camera.Unproject(u, v, z);
      for (int k = 0; k < 3; ++k) out->add_points_c(static_cast<float>(p[k]));
      values.push_back(static_cast<char>(grey.empty() ? 128 : grey.at<uint8_t>(v, u)));
    }
  }
  out->set_grey(std::move(values));
  return command;
}

proto::Command StrokeCommand(const laser::PointerStroke& stroke, uint64_t stroke_id,
                             double brush_radius_m) {
  proto::Command command;
  proto::LaserStroke* out = command.mutable_stroke();
  out->set_stroke_id(stroke_id);
  out->set_brush_radius_m(static_cast<float>(brush_radius_m));
  out->set_gesture(laser::GestureName(stroke.gesture));
  for (const laser::TrackPoint& p : stroke.points) {
    for (int k = 0; k < 3; ++k) out->add_points_w(static_cast<float>(p.point_W[k]));
    out->add_stamps_ns(p.stamp_ns);
  }
  return command;
}

}  // namespace paintbrush::client
