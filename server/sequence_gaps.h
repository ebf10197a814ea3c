// Messages missing from each sender's numbering on one stream. A client numbers its envelopes
// on each stream one by one (common/transport/remote_map_service.cc), so a jump from 5 to 8
// says that 6 and 7 were dropped inside the transport: a keep-last history overwritten before
// the server took them, or fragments lost and no longer held by the writer to be sent again.
// Senders are keyed by the DDS participant that wrote the envelope and the ids it sends for, so
// two processes under one client id count apart.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>
#include <unordered_map>

namespace paintbrush::server {

// Not thread safe: one per stream, used by the thread that reads it.
class SequenceGaps {
 public:
  using Clock = std::chrono::steady_clock;
  // A jump over this many is a new numbering, not a loss. A client's numbering never restarts
  // within one writer, so this only bounds what a lying sender adds to the count per message;
  // a real burst that outruns a busy server loses thousands at once.
  static constexpr uint64_t kMaxGap = uint64_t{1} << 20;

  // Senders silent for forget_after_s are forgotten (their next message starts anew).
  explicit SequenceGaps(double forget_after_s) : forget_after_(forget_after_s) {}

  // Notes message `seq` of a sender; returns how many of its messages it shows missing. The
  // last seq again (a resend) counts nothing, nor does a lower one or a jump over kMaxGap,
  // from which the sender's numbering starts anew.
  uint64_t Note(const std::string& writer, const std::string& session_id,
                const std::string& client_id, uint64_t seq, Clock::time_point now);
  size_t Senders() const { return senders_.size(); }

 private:
  struct Sender {
    uint64_t last_seq;
    Clock::time_point seen;
  };
  void Prune(Clock::time_point now);

  const std::chrono::duration<double> forget_after_;
  std::unordered_map<std::string, Sender> senders_;
  Clock::time_point last_prune_{};
};

}  // namespace paintbrush::server
