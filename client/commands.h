// The commands a client sends (proto/command.proto): spoken-style text ("label tree", "train",
// "highlight door and crossing") parsed into Command messages (stands in for voice: a speech
// recogniser's text goes through the same parser later), and finished laser strokes as messages.
#pragma once

#include <string>
#include <string_view>

#include "client/laser/stroke_segmenter.h"
#include "common/rgbd_frame.h"
#include "common/status.h"
#include "proto/command.pb.h"

namespace paintbrush::client {

// Words are separated by spaces and compared without case; class names keep their words joined
// by single spaces, lower-cased. Understood:
//   label [stroke N] [as] NAME      the latest stroke (or stroke N) is NAME
//   this is [a|an] NAME             the same as "label NAME"
//   annotate | train | test | always on | mode MODE     MODE: annotate, train, test, always-on
//   highlight NAME[, NAME | and NAME ...]   views show these classes, the rest grey
//   highlight what i point at | highlight pointed   the class under the laser dot, as it moves
//   ... with depth [from NEAR to FAR]   (after a highlight) also dimmed with depth
//   show depth [from NEAR to FAR]   depth to brightness, near bright (metres)
//   show labels | show colour       views show class colours / fused colour
//   rename OLD to NEW
//   nearest CLASS [to MEMBER]       the object layer's CLASS nearest to MEMBER (or the sender)
//   objects [of class] CLASS within R [m|metres] [of MEMBER]   the layer's CLASS within R metres
// INVALID_ARGUMENT saying what was not understood.
Result<proto::Command> ParseTextCommand(std::string_view text);

// A command back as text, for logs ("label stroke 3 as tree").
std::string DescribeCommand(const proto::Command& command);

// A keyframe of the glasses for the relative pose: every `step`th pixel of the frame's depth
// within (0.3, 8) m (where stereo is good to a few centimetres) as a camera-frame point with its
// grey value, and the frame's odometry pose.
proto::Command KeyframeCommand(const RgbdFrame& frame, uint64_t frame_index,
                               const std::string& reason, int step = 6);

// A finished stroke as the command that sends it (points and stamps, gesture, brush radius).
proto::Command StrokeCommand(const laser::PointerStroke& stroke, uint64_t stroke_id,
                             double brush_radius_m);

}  // namespace paintbrush::client
