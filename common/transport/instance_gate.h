// A gate inside DDS for the instances (client keys) of the streams a server reads: each writer
// may bring only so many keys the gate has not seen per second. Cyclone asks a topic's filter
// before its reader stores a sample, and for a sample of a key the reader does not hold yet
// before it creates the instance, so a flood under ever new client ids is dropped before it
// costs an instance, its hash-table slots (which Cyclone never shrinks) or a copy of the payload.
// Dropped samples count as delivered (a reliable writer does not send them again) and are
// counted here.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <unordered_map>

#include "common/status.h"
#include "common/transport/dds_transport.h"
#include "common/transport/streams.h"

namespace paintbrush::transport {

struct InstanceGateOptions {
  double new_keys_per_s_per_writer = 10;  // tokens a writer earns per second
  double burst = 10;                      // tokens a writer may save up
  double forget_after_s = 60;             // a key unseen this long must pass the gate again
};

// Thread safe: Cyclone's receive threads call it for every data sample of the gated topics.
class InstanceGate {
 public:
  using Clock = std::chrono::steady_clock;

  // Gates the topics of `kinds` of `participant` (every reader of them in this process). The gate
  // must outlive the participant: Cyclone may call the filter until its topics are deleted.
  static Result<std::unique_ptr<InstanceGate>> Install(const Participant& participant,
                                                       std::span<const MessageKind> kinds,
                                                       const InstanceGateOptions& options);
  InstanceGate(const InstanceGate&) = delete;
  InstanceGate& operator=(const InstanceGate&) = delete;

  // Whether a sample of key `instance` from writer `writer` (Cyclone's handles) passes at `now`.
  // Installed gates are asked by Cyclone; public for tests.
  bool Admit(uint64_t instance, uint64_t writer, Clock::time_point now);
  // True once Install has made the gate; read by the filter before anything else of the gate.
  bool installed() const { return installed_.load(std::memory_order_acquire); }
  // Samples dropped so far, and the keys known now.
  uint64_t refused() const;
  size_t known_keys() const;

 private:
  struct Bucket {
    double tokens;
    Clock::time_point refilled;
    Clock::time_point used;
  };
  explicit InstanceGate(const InstanceGateOptions& options) : options_(options) {}
  void PruneLocked(Clock::time_point now);

  const InstanceGateOptions options_;
  std::atomic<bool> installed_{false};
  mutable std::mutex mutex_;
  std::unordered_map<uint64_t, Clock::time_point> known_;  // key's instance handle -> last seen
  std::unordered_map<uint64_t, Bucket> writers_;           // by writer's instance handle
  uint64_t refused_ = 0;
  Clock::time_point last_prune_{};
};

}  // namespace paintbrush::transport
