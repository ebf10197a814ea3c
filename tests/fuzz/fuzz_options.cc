// libFuzzer target: server options as proto text (deploy/server.pbtxt's format): parsed with
// unknown fields rejected, then the admission block's ranges checked.
#include <cstddef>
#include <cstdint>
#include <string>

#include "common/options.h"
#include "proto/server_options.pb.h"
#include "server/admission.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  paintbrush::proto::ServerOptions options;
  if (!paintbrush::MergeOptionsText(text, "fuzz input", &options).ok()) return 0;
  (void)paintbrush::server::ValidateAdmissionOptions(options.admission());
  return 0;
}
