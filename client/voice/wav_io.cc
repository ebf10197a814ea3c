#include "client/voice/wav_io.h"

#include <array>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>

namespace paintbrush::client::voice {
namespace {

uint32_t Le32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return u[0] | (u[1] << 8) | (u[2] << 16) | (static_cast<uint32_t>(u[3]) << 24);
}
uint16_t Le16(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<uint16_t>(u[0] | (u[1] << 8));
}
void PutLe32(uint32_t v, std::string* out) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void PutLe16(uint16_t v, std::string* out) {
  out->push_back(static_cast<char>(v & 0xff));
  out->push_back(static_cast<char>(v >> 8));
}

Status Bad(const std::string& name, const std::string& why) {
  return {StatusCode::kInvalidArgument, name + ": " + why};
}

struct Format {
  int channels = 0, rate = 0;
};

// Reads the "fmt " chunk's body; INVALID_ARGUMENT unless it is 16-bit PCM.
Result<Format> ReadFormat(std::istream& in, uint32_t size, const std::string& name) {
  if (size < 16 || size > 4096)
    return Bad(name, "WAV format chunk of " + std::to_string(size) + " bytes");
  std::string body(size, '\0');
  if (!in.read(body.data(), size)) return Bad(name, "WAV ends inside its format chunk");
  const uint16_t tag = Le16(&body[0]);
  const uint16_t bits = Le16(&body[14]);
  // WAVE_FORMAT_EXTENSIBLE carries the real tag in its sub-format's first two bytes.
  const uint16_t real_tag = tag == 0xFFFE && size >= 26 ? Le16(&body[24]) : tag;
  Format format{Le16(&body[2]), static_cast<int>(Le32(&body[4]))};
  if (real_tag != 1 || bits != 16) {
    return Bad(name, "WAV is format " + std::to_string(real_tag) + " with " + std::to_string(bits) +
                         " bits per sample; only 16-bit PCM is read");
  }
  if (format.channels < 1 || format.channels > 16 || format.rate < 4000 || format.rate > 192000) {
    return Bad(name, "WAV has " + std::to_string(format.channels) + " channels at " +
                         std::to_string(format.rate) + " Hz");
  }
  return format;
}

// The data chunk's samples, averaged over channels; `size` 0 or 0xFFFFFFFF: to the end.
Audio ReadSamples(std::istream& in, uint32_t size, const Format& format) {
  const bool to_end = size == 0 || size == 0xFFFFFFFFu;
  std::string bytes;
  if (to_end) {
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  } else {
    bytes.resize(size);
    in.read(bytes.data(), size);
    bytes.resize(static_cast<size_t>(in.gcount()));  // a truncated file keeps what it has
  }
  Audio audio;
  audio.sample_rate = format.rate;
  const size_t frame_bytes = 2 * static_cast<size_t>(format.channels);
  audio.samples.reserve(bytes.size() / frame_bytes);
  for (size_t at = 0; at + frame_bytes <= bytes.size(); at += frame_bytes) {
    int sum = 0;
    for (int c = 0; c < format.channels; ++c) {
      sum += static_cast<int16_t>(Le16(&bytes[at + 2 * static_cast<size_t>(c)]));
    }
    audio.samples.push_back(static_cast<int16_t>(sum / format.channels));
  }
  return audio;
}

}  // namespace

Result<Audio> ReadWav(std::istream& in, const std::string& name) {
  std::array<char, 12> riff{};
  if (!in.read(riff.data(), riff.size()) || std::memcmp(riff.data(), "RIFF", 4) != 0 ||
      std::memcmp(riff.data() + 8, "WAVE", 4) != 0) {
    return Bad(name, "not a WAV file (no RIFF/WAVE header)");
  }
  std::optional<Format> format;
  std::array<char, 8> chunk{};
  while (in.read(chunk.data(), chunk.size())) {
    const uint32_t size = Le32(chunk.data() + 4);
    if (std::memcmp(chunk.data(), "fmt ", 4) == 0) {
      Result<Format> read = ReadFormat(in, size, name);
      if (!read.ok()) return read.status();
      format = *read;
    } else if (std::memcmp(chunk.data(), "data", 4) == 0) {
      if (!format) return Bad(name, "WAV data comes before its format chunk");
      return ReadSamples(in, size, *format);
    } else if (!in.ignore(size + (size & 1))) {
      break;
    }
  }
  return Bad(name, "WAV has no data chunk");
}

Result<Audio> ReadWavFile(const std::string& path) {
  if (path == "-") return ReadWav(std::cin, "standard input");
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kNotFound, path + ": cannot open");
  return ReadWav(in, path);
}

Status WriteWavFile(const std::string& path, const Audio& audio) {
  const auto data_bytes = static_cast<uint32_t>(2 * audio.samples.size());
  std::string out = "RIFF";
  PutLe32(36 + data_bytes, &out);
  out += "WAVEfmt ";
  PutLe32(16, &out);
  PutLe16(1, &out);  // PCM
  PutLe16(1, &out);  // mono
  PutLe32(static_cast<uint32_t>(audio.sample_rate), &out);
  PutLe32(static_cast<uint32_t>(audio.sample_rate) * 2, &out);
  PutLe16(2, &out);
  PutLe16(16, &out);
  out += "data";
  PutLe32(data_bytes, &out);
  for (int16_t s : audio.samples) PutLe16(static_cast<uint16_t>(s), &out);
  std::ofstream file(path, std::ios::binary);
  if (!file || !file.write(out.data(), static_cast<std::streamsize>(out.size()))) {
    return {StatusCode::kInvalidArgument, path + ": cannot write"};
  }
  return Status::Ok();
}

}  // namespace paintbrush::client::voice
