#include "server/frame_queue.h"

#include <chrono>
#include <utility>

namespace paintbrush::server {

std::string FrameQueue::KeyOf(const transport::Envelope& frame) {
  // The session id's length first, so that no two (session, client) pairs share a key.
  return std::to_string(frame.session_id.size()) + ':' + frame.session_id + frame.client_id;
}

std::optional<transport::Envelope> FrameQueue::Put(transport::Envelope frame) {
  std::string key = KeyOf(frame);
  std::optional<transport::Envelope> replaced;
  {
    const std::lock_guard lock(mutex_);
    Slot& slot = slots_[key];
    replaced = std::exchange(slot.waiting, std::move(frame));
    if (replaced || slot.busy) return replaced;
    ready_.push_back(std::move(key));
  }
  ready_cv_.notify_one();
  return std::nullopt;
}

std::optional<transport::Envelope> FrameQueue::Take(double timeout_s) {
  std::unique_lock lock(mutex_);
  if (!ready_cv_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                          [this] { return stopped_ || !ready_.empty(); }) ||
      stopped_) {
    return std::nullopt;
  }
  Slot& slot = slots_.at(ready_.front());
  ready_.pop_front();
  slot.busy = true;
  return std::exchange(slot.waiting, std::nullopt);
}

void FrameQueue::Done(const transport::Envelope& frame) {
  std::string key = KeyOf(frame);
  {
    const std::lock_guard lock(mutex_);
    auto it = slots_.find(key);
    if (it == slots_.end()) return;
    it->second.busy = false;
    if (!it->second.waiting) {
      slots_.erase(it);
      return;
    }
    ready_.push_back(std::move(key));
  }
  ready_cv_.notify_one();
}

void FrameQueue::Stop() {
  {
    const std::lock_guard lock(mutex_);
    stopped_ = true;
  }
  ready_cv_.notify_all();
}

size_t FrameQueue::Waiting() const {
  const std::lock_guard lock(mutex_);
  size_t waiting = 0;
  for (const auto& [key, slot] : slots_) waiting += slot.waiting.has_value();
  return waiting;
}

}  // namespace paintbrush::server
