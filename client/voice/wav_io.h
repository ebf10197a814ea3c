// WAV files and streams: the recordings paintbrush-client --voice reads and the spoken cues
// --speak-out writes. 16-bit PCM only (what microphones, sox and espeak-ng give); several channels
// are averaged into one.
#pragma once

#include <istream>
#include <string>

#include "client/voice/audio.h"
#include "common/status.h"

namespace paintbrush::client::voice {

// A WAV read to its end. A stream's header may give 0 or 0xFFFFFFFF as the data size (a writer
// that did not know the length, such as `sox ... -t wav -` or `arecord`): the data then runs to
// the end of the stream. INVALID_ARGUMENT for anything but 16-bit PCM WAV, saying what it is.
Result<Audio> ReadWav(std::istream& in, const std::string& name);
// The file at `path` ("-" for standard input); NOT_FOUND when it cannot be opened.
Result<Audio> ReadWavFile(const std::string& path);

// 16-bit mono PCM WAV. INVALID_ARGUMENT when the file cannot be written.
Status WriteWavFile(const std::string& path, const Audio& audio);

}  // namespace paintbrush::client::voice
