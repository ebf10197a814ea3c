#include "common/transport/instance_gate.h"

#include <algorithm>
#include <string>

#include <dds/dds.h>

namespace paintbrush::transport {
namespace {

bool AdmitSample(const dds_sample_info_t* info, void* arg) {
  auto* gate = static_cast<InstanceGate*>(arg);
  // Cyclone hands the filter to its receive threads without a synchronisation ThreadSanitizer
  // can see (it is not instrumented); this acquire pairs with Install's release.
  if (!gate->installed()) return true;
  return gate->Admit(info->instance_handle, info->publication_handle, InstanceGate::Clock::now());
}

}  // namespace

Result<std::unique_ptr<InstanceGate>> InstanceGate::Install(const Participant& participant,
                                                            std::span<const MessageKind> kinds,
                                                            const InstanceGateOptions& options) {
  if (!(options.new_keys_per_s_per_writer > 0) || !(options.burst >= 1) ||
      !(options.forget_after_s > 0)) {
    return Status(StatusCode::kInvalidArgument,
                  "instance gate: rate and forget time must be positive and the burst at least 1");
  }
  std::unique_ptr<InstanceGate> gate(new InstanceGate(options));
  gate->installed_.store(true, std::memory_order_release);  // before any filter can call it
  for (size_t k = 0; k < kinds.size(); ++k) {
    dds_topic_filter filter{};
    filter.mode = DDS_TOPIC_FILTER_SAMPLEINFO_ARG;
    filter.f.sampleinfo_arg = &AdmitSample;
    filter.arg = gate.get();
    const dds_return_t rc = dds_set_topic_filter_extended(participant.TopicOf(kinds[k]), &filter);
    if (rc != DDS_RETCODE_OK) {
      // The gate goes away with this error: no topic may keep calling it.
      const dds_topic_filter none{};
      for (size_t j = 0; j < k; ++j) {
        dds_set_topic_filter_extended(participant.TopicOf(kinds[j]), &none);
      }
      return Status(StatusCode::kInternal, std::string("dds_set_topic_filter_extended on ") +
                                               TopicName(kinds[k]) + ": " + dds_strretcode(rc));
    }
  }
  return gate;
}

bool InstanceGate::Admit(uint64_t instance, uint64_t writer, Clock::time_point now) {
  const std::lock_guard lock(mutex_);
  if (now - last_prune_ > std::chrono::seconds(1)) PruneLocked(now);
  if (auto known = known_.find(instance); known != known_.end()) {
    known->second = now;
    return true;
  }
  auto [it, added] = writers_.try_emplace(writer, Bucket{options_.burst, now, now});
  Bucket& bucket = it->second;
  if (!added) {
    const double earned = std::chrono::duration<double>(now - bucket.refilled).count() *
                          options_.new_keys_per_s_per_writer;
    bucket.tokens = std::min(options_.burst, bucket.tokens + std::max(0.0, earned));
    bucket.refilled = now;
  }
  bucket.used = now;
  if (bucket.tokens < 1) {
    ++refused_;
    return false;
  }
  bucket.tokens -= 1;
  known_.emplace(instance, now);
  return true;
}

void InstanceGate::PruneLocked(Clock::time_point now) {
  last_prune_ = now;
  const auto forget = std::chrono::duration<double>(options_.forget_after_s);
  std::erase_if(known_, [&](const auto& entry) { return now - entry.second > forget; });
  // A writer idle that long has a full bucket again: forgetting it changes nothing.
  std::erase_if(writers_, [&](const auto& entry) { return now - entry.second.used > forget; });
}

uint64_t InstanceGate::refused() const {
  const std::lock_guard lock(mutex_);
  return refused_;
}

size_t InstanceGate::known_keys() const {
  const std::lock_guard lock(mutex_);
  return known_.size();
}

}  // namespace paintbrush::transport
