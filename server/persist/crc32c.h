// CRC32C (Castagnoli), the checksum of journal records and snapshot files.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace paintbrush::persist {

// Extends `crc` (0 to start) over `size` bytes.
uint32_t Crc32c(const void* data, size_t size, uint32_t crc = 0);
inline uint32_t Crc32c(std::string_view bytes, uint32_t crc = 0) {
  return Crc32c(bytes.data(), bytes.size(), crc);
}

}  // namespace paintbrush::persist
