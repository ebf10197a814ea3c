// Live audio through ALSA: recording from a microphone for the recogniser, playing spoken cues.
// Blocking calls on a device name as `arecord -D` / `aplay -D` take it ("default", "hw:1,0").
#pragma once

#include <string>

#include "client/voice/audio.h"
#include "common/status.h"

namespace paintbrush::client::voice {

// `seconds` of mono 16-bit audio at `rate` Hz from the capture device. UNAVAILABLE when the
// device cannot be opened or configured, saying ALSA's reason.
Result<Audio> CaptureFromAlsa(const std::string& device, double seconds, int rate = 16000);

// Plays the audio on the playback device and returns when it has been played. UNAVAILABLE as
// for capture.
Status PlayOnAlsa(const std::string& device, const Audio& audio);

}  // namespace paintbrush::client::voice
