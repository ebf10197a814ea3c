#include "server/sequence_gaps.h"

#include <iterator>

namespace paintbrush::server {

uint64_t SequenceGaps::Note(const std::string& writer, const std::string& session_id,
                            const std::string& client_id, uint64_t seq, Clock::time_point now) {
  if (now - last_prune_ > forget_after_ / 4) Prune(now);
  // Lengths first, so that no two senders share a key.
  const std::string key = std::to_string(writer.size()) + ':' + writer +
                          std::to_string(session_id.size()) + ':' + session_id + client_id;
  auto [it, inserted] = senders_.try_emplace(key, Sender{seq, now});
  Sender& sender = it->second;
  sender.seen = now;
  if (inserted || seq == sender.last_seq) return 0;  // the first, or a resend
  const bool renumbered = seq < sender.last_seq || seq - sender.last_seq - 1 > kMaxGap;
  const uint64_t missing = renumbered ? 0 : seq - sender.last_seq - 1;
  sender.last_seq = seq;
  return missing;
}

void SequenceGaps::Prune(Clock::time_point now) {
  last_prune_ = now;
  for (auto it = senders_.begin(); it != senders_.end();) {
    it = now - it->second.seen > forget_after_ ? senders_.erase(it) : std::next(it);
  }
}

}  // namespace paintbrush::server
