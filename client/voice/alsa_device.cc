#include "client/voice/alsa_device.h"

#include <alsa/asoundlib.h>

#include <memory>

namespace paintbrush::client::voice {
namespace {

struct PcmCloser {
  void operator()(snd_pcm_t* pcm) const { snd_pcm_close(pcm); }
};
using Pcm = std::unique_ptr<snd_pcm_t, PcmCloser>;

Status AlsaError(const std::string& device, const std::string& what, int error) {
  return {StatusCode::kUnavailable,
          "ALSA device \"" + device + "\": " + what + ": " + snd_strerror(error)};
}

// The device opened for mono S16 at `rate`, with a quarter second of latency.
Result<Pcm> Open(const std::string& device, snd_pcm_stream_t direction, int rate) {
  snd_pcm_t* raw = nullptr;
  if (int e = snd_pcm_open(&raw, device.c_str(), direction, 0); e < 0) {
    return AlsaError(device, "cannot open", e);
  }
  Pcm pcm(raw);
  if (int e = snd_pcm_set_params(raw, SND_PCM_FORMAT_S16_LE, SND_PCM_ACCESS_RW_INTERLEAVED, 1,
                                 static_cast<unsigned>(rate), 1, 250000);
      e < 0) {
    return AlsaError(
        device, "cannot play or record mono 16-bit audio at " + std::to_string(rate) + " Hz", e);
  }
  return pcm;
}

}  // namespace

Result<Audio> CaptureFromAlsa(const std::string& device, double seconds, int rate) {
  Result<Pcm> pcm = Open(device, SND_PCM_STREAM_CAPTURE, rate);
  if (!pcm.ok()) return pcm.status();
  Audio audio = Silence(seconds, rate);
  size_t done = 0;
  while (done < audio.samples.size()) {
    snd_pcm_sframes_t got =
        snd_pcm_readi(pcm->get(), audio.samples.data() + done, audio.samples.size() - done);
    if (got < 0) got = snd_pcm_recover(pcm->get(), static_cast<int>(got), 1);
    if (got < 0) return AlsaError(device, "read failed", static_cast<int>(got));
    done += static_cast<size_t>(got);
  }
  return audio;
}

Status PlayOnAlsa(const std::string& device, const Audio& audio) {
  Result<Pcm> pcm = Open(device, SND_PCM_STREAM_PLAYBACK, audio.sample_rate);
  if (!pcm.ok()) return pcm.status();
  size_t done = 0;
  while (done < audio.samples.size()) {
    snd_pcm_sframes_t put =
        snd_pcm_writei(pcm->get(), audio.samples.data() + done, audio.samples.size() - done);
    if (put < 0) put = snd_pcm_recover(pcm->get(), static_cast<int>(put), 1);
    if (put < 0) return AlsaError(device, "write failed", static_cast<int>(put));
    done += static_cast<size_t>(put);
  }
  snd_pcm_drain(pcm->get());
  return Status::Ok();
}

}  // namespace paintbrush::client::voice
