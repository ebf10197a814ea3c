// libFuzzer target: a DepthFrame payload as the server's edge takes it: parsed, checked by the
// cost model (server/admission.h), then decoded and validated (common/frame_codec.h). Nothing may
// crash, hang or allocate beyond the limits.
#include <cstddef>
#include <cstdint>

#include "common/frame_codec.h"
#include "proto/frame.pb.h"
#include "server/admission.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static paintbrush::server::Admission admission(paintbrush::server::DefaultAdmissionOptions());
  paintbrush::proto::DepthFrame frame;
  if (!frame.ParseFromArray(data, static_cast<int>(size))) return 0;
  if (!admission.CheckFrame(frame).ok()) return 0;
  const paintbrush::DecodeLimits limits{admission.options().max_frame_pixels()};
  (void)paintbrush::FrameFromProto(frame, limits);
  return 0;
}
