// Keeps a client's loop at a fixed rate, as a sensor would.
#pragma once

#include <chrono>
#include <thread>

namespace paintbrush::client {

// Waits for the next tick of rate_hz (0 or less: no wait, as fast as it goes). A late tick is not
// made up for, as a sensor's frame would not be: after a stall the loop goes on at its rate from
// then instead of bursting the frames it missed at the server (and into its rate limits).
// NOT thread safe.
class Pacer {
 public:
  using Clock = std::chrono::steady_clock;

  explicit Pacer(double rate_hz) : rate_hz_(rate_hz), next_(Clock::now()) {}

  void Wait() {
    if (!(rate_hz_ > 0)) return;
    const Clock::time_point now = Clock::now();
    if (next_ > now) {
      std::this_thread::sleep_until(next_);
    } else {
      next_ = now;
    }
    next_ +=
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1 / rate_hz_));
  }

 private:
  const double rate_hz_;
  Clock::time_point next_;
};

}  // namespace paintbrush::client
