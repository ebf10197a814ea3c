// Frames waiting to be fused, one slot per client (session and client id). A client's newer
// frame replaces its older waiting one (latest wins: a busy server fuses each client's newest
// frame, and says so to the sender of the one replaced), and workers take clients in the order
// their frames became ready, never two frames of one client at once. So each client's frames
// fuse in order, and one client's large or frequent frames cannot queue another's behind them.
#pragma once

#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>

#include "common/transport/dds_transport.h"

namespace paintbrush::server {

// Thread safe. Holds at most one waiting frame per client; a slot lives only while its client
// has a frame waiting or being fused.
class FrameQueue {
 public:
  // Puts `frame` in its client's slot; returns the waiting frame it replaced, if any.
  std::optional<transport::Envelope> Put(transport::Envelope frame);
  // The frame of the client that has waited longest, waiting up to timeout_s for one; nullopt
  // on timeout or after Stop(). Its client takes no other frame until Done(frame).
  std::optional<transport::Envelope> Take(double timeout_s);
  // The frame from Take has been handled: its client's next frame may be taken.
  void Done(const transport::Envelope& frame);
  // Wakes every Take; later calls return nullopt at once.
  void Stop();
  // Frames waiting (not being handled).
  size_t Waiting() const;

 private:
  struct Slot {
    std::optional<transport::Envelope> waiting;
    bool busy = false;  // a frame of this client is between Take and Done
  };
  static std::string KeyOf(const transport::Envelope& frame);

  mutable std::mutex mutex_;
  std::condition_variable ready_cv_;
  // Guarded by mutex_.
  std::unordered_map<std::string, Slot> slots_;
  std::deque<std::string> ready_;  // clients with a frame waiting and none busy, oldest first
  bool stopped_ = false;
};

}  // namespace paintbrush::server
