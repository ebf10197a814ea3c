// libFuzzer target: a Command payload through the edge's checks: strokes by the cost model,
// class names by the safe-text rule. Refusal messages must be printable ASCII (they are echoed
// to other users' screens): anything else aborts.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "proto/command.pb.h"
#include "server/admission.h"

namespace {

void ExpectPrintable(const std::string& message) {
  for (unsigned char c : message) {
    if (c < 0x20 || c >= 0x7f) std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static paintbrush::server::Admission admission(paintbrush::server::DefaultAdmissionOptions());
  paintbrush::proto::Command command;
  if (!command.ParseFromArray(data, static_cast<int>(size))) return 0;
  if (command.has_stroke()) {
    const paintbrush::proto::LaserStroke& stroke = command.stroke();
    if (stroke.points_w_size() % 3 == 0) (void)admission.CheckStroke(stroke, 0.04);
  }
  if (command.has_label()) {
    ExpectPrintable(admission.CheckClassText(command.label().class_name()).message());
  }
  if (command.has_rename()) {
    ExpectPrintable(admission.CheckClassText(command.rename().to()).message());
  }
  return 0;
}
