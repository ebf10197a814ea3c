// The simulated clients of paintbrush-load: a mapper that replays the street walk's precomputed
// frames, pose-only users that walk near it asking for views, and viewers that read the map
// blocks. Each is one thread with its own DDS participant and ids; together they fill one tally.
#pragma once

#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "common/geometry.h"
#include "common/status.h"
#include "proto/frame.pb.h"
#include "proto/load_options.pb.h"
#include "proto/transport_options.pb.h"

namespace paintbrush::load {

using Clock = std::chrono::steady_clock;

// The mapper's walk: frames encoded once, and the poses they carry, replayed there and back.
// Immutable after construction: thread safe.
class ReplayWalk {
 public:
  ReplayWalk(std::vector<proto::DepthFrame> frames, std::vector<Eigen::Isometry3d> T_W_C,
             PinholeCamera camera, double rate_hz)
      : frames_(std::move(frames)), poses_(std::move(T_W_C)), camera_(camera), rate_hz_(rate_hz) {}

  // The walk's frame index of replay tick `tick` (there and back: 0, 1, ..., n-1, n-2, ..., 1, 0).
  int IndexOfTick(int64_t tick) const;
  const proto::DepthFrame& FrameOfTick(int64_t tick) const { return frames_[IndexOfTick(tick)]; }
  // The mapper's pose `t_s` seconds into the replay, between frames interpolated.
  Eigen::Isometry3d PoseAt(double t_s) const;
  const PinholeCamera& camera() const { return camera_; }
  double rate_hz() const { return rate_hz_; }
  size_t frames() const { return frames_.size(); }

 private:
  const std::vector<proto::DepthFrame> frames_;
  const std::vector<Eigen::Isometry3d> poses_;
  const PinholeCamera camera_;
  const double rate_hz_;
};

// Everything the clients measured while the tally was open. Thread safe.
class LoadTally {
 public:
  struct Totals {
    std::vector<double> view_latency_ms;        // pose sent -> view received, every view
    std::map<std::string, int64_t> user_views;  // views per pose-only user
    int64_t views = 0, view_refusals = 0, views_unanswered = 0, view_slots_skipped = 0;
    int64_t frames_sent = 0, frames_fused = 0, frames_refused = 0, frames_unanswered = 0;
    int64_t frames_dropped = 0;  // replay slots passed while the previous frame was in flight
    int64_t commands_sent = 0, commands_ok = 0, commands_refused = 0, commands_lost = 0;
    int64_t map_blocks = 0, map_block_bytes = 0;
    std::map<std::string, int64_t> refusals;  // by status code name
  };

  // Counting starts at Open() and stops at Close(); what happens outside is not counted.
  void Open() { open_ = true; }
  void Close() { open_ = false; }
  bool open() const { return open_; }

  void View(const std::string& user, double latency_ms);
  void ViewFailed(const Status& status);
  void ViewSlotsSkipped(int64_t slots);
  void Frame(const Status& status);
  void FramesDropped(int64_t frames);
  void Command(const Status& status);
  void MapBlocks(int64_t blocks, int64_t bytes);
  Totals Snapshot() const;

 private:
  // True for an answer that came from the server (OK or a refusal); false for a timeout or a
  // vanished server.
  static bool Answered(const Status& status);
  std::atomic<bool> open_{false};
  mutable std::mutex mutex_;
  Totals totals_;  // guarded by mutex_
};

// The acknowledged commands, one line each ("CLIENT KIND [CLASS]") appended to a file with one
// write() per line, so a process killed at any point leaves whole lines of what it was told.
// Without a file it only counts. Thread safe.
class AckLog {
 public:
  // `path` empty: count only.
  static Result<std::unique_ptr<AckLog>> Open(const std::string& path);
  ~AckLog();
  AckLog(const AckLog&) = delete;
  AckLog& operator=(const AckLog&) = delete;

  void Acknowledged(const std::string& client, const std::string& kind,
                    const std::string& detail = "");
  int64_t count() const { return count_; }

 private:
  explicit AckLog(int fd) : fd_(fd) {}
  const int fd_;  // -1: no file
  std::atomic<int64_t> count_{0};
};

// What every simulated client shares.
struct ClientContext {
  proto::TransportOptions transport;
  std::string session_id;
  proto::LoadOptions options;
  const ReplayWalk* walk = nullptr;    // not owned
  Clock::time_point replay_start;      // tick 0 of the replay, for the mapper and the users
  LoadTally* tally = nullptr;          // not owned
  std::atomic<bool>* stop = nullptr;   // set when the run is over
  std::atomic<int>* joined = nullptr;  // clients connected and joined so far
  AckLog* acked = nullptr;             // not owned; every acknowledged command
};

// The loops, each run on its own thread until *context.stop; `index` numbers clients of a kind
// from 0. A client that cannot connect or join returns why; otherwise OK once stopped.
Status RunMapper(const ClientContext& context, int index);
Status RunPoseUser(const ClientContext& context, int index);
Status RunViewer(const ClientContext& context, int index);

}  // namespace paintbrush::load
