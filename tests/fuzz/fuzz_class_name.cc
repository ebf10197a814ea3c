// libFuzzer target: class names as bytes. An accepted name holds no byte below 0x20 and no DEL;
// every refusal and every quoted echo is printable ASCII (a name's own letters aside when it is
// accepted). Anything else aborts.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "server/semantics/class_name.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view name(reinterpret_cast<const char*>(data), size);
  const paintbrush::Status status = paintbrush::semantics::CheckClassName(name);
  if (status.ok()) {
    if (name.size() > paintbrush::semantics::kMaxClassNameBytes) std::abort();
    for (unsigned char c : name) {
      if (c < 0x20 || c == 0x7f) std::abort();
    }
    return 0;
  }
  for (unsigned char c : status.message()) {
    if (c < 0x20 || c >= 0x7f) std::abort();
  }
  for (unsigned char c : paintbrush::semantics::QuotedForMessage(name)) {
    if (c < 0x20 || c >= 0x7f) std::abort();
  }
  return 0;
}
