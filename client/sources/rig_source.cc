#include "client/sources/rig_source.h"

#include <map>

#include "client/datasets/sim_dataset.h"
#include "client/sim/street_simulator.h"
#include "client/sources/frame_source.h"

namespace paintbrush::client {
namespace {

RigFrame FromSimFrame(const sim::SimFrame& frame, std::string laser_class) {
  RigFrame out;
  out.index = frame.index;
  out.stamp_ns = frame.stamp_ns;
  out.camera = frame.camera;
  out.baseline_m = frame.baseline_m;
  out.left_bgr = frame.left_bgr;
  out.right_bgr = frame.right_bgr;
  out.ir_left = frame.ir_left;
  out.ir_right = frame.ir_right;
  out.T_W_C_truth = frame.T_W_C;
  if (frame.laser.on && frame.laser.hit) out.truth_laser_class = std::move(laser_class);
  return out;
}

// The simulated rig walking the street, rendered live.
class StreetRigSource : public RigSource {
 public:
  StreetRigSource(std::unique_ptr<sim::StreetSimulator> sim, uint64_t first_frame,
                  uint64_t max_frames)
      : sim_(std::move(sim)), first_(first_frame), max_frames_(max_frames), next_(first_frame) {}
  std::string Describe() const override {
    return "street rig seed=" + std::to_string(sim_->options().seed) + " " +
           std::to_string(camera().width) + "x" + std::to_string(camera().height) + " from frame " +
           std::to_string(first_) +
           (max_frames_ == 0 ? " endless" : " frames=" + std::to_string(max_frames_));
  }
  PinholeCamera camera() const override { return sim_->rig().camera(); }
  double baseline_m() const override { return sim_->options().rig.baseline_m; }
  bool HasNext() const override { return max_frames_ == 0 || next_ < first_ + max_frames_; }
  Result<RigFrame> Next() override {
    if (!HasNext()) return Status(StatusCode::kNotFound, Describe() + ": no frames left");
    const sim::SimFrame frame = sim_->Frame(next_++);
    return FromSimFrame(frame, sim_->world().ClassName(frame.laser.class_id));
  }

 private:
  const std::unique_ptr<sim::StreetSimulator> sim_;
  const uint64_t first_, max_frames_;
  uint64_t next_;
};

// A rig recorded by paintbrush-sim, replayed bit-exactly.
class DatasetRigSource : public RigSource {
 public:
  DatasetRigSource(std::unique_ptr<sim::SimDatasetReader> reader, std::string dir,
                   uint64_t first_frame, uint64_t max_frames)
      : reader_(std::move(reader)), dir_(std::move(dir)) {
    next_ = std::min<uint64_t>(first_frame, reader_->size());
    limit_ =
        max_frames == 0 ? reader_->size() : std::min<uint64_t>(next_ + max_frames, reader_->size());
    for (const proto::SimClass& c : reader_->manifest().classes()) names_[c.id()] = c.name();
  }
  std::string Describe() const override {
    return "sim_dataset rig " + dir_ + " frames=" + std::to_string(limit_);
  }
  PinholeCamera camera() const override { return reader_->camera(); }
  double baseline_m() const override { return reader_->manifest().baseline_m(); }
  bool HasNext() const override { return next_ < limit_; }
  Result<RigFrame> Next() override {
    if (!HasNext()) return Status(StatusCode::kNotFound, Describe() + ": no frames left");
    Result<sim::SimFrame> frame = reader_->Frame(next_++);
    if (!frame.ok()) return frame.status();
    auto name = names_.find(frame->laser.class_id);
    return FromSimFrame(*frame, name != names_.end() ? name->second : std::string());
  }

 private:
  const std::unique_ptr<sim::SimDatasetReader> reader_;
  const std::string dir_;
  std::map<uint32_t, std::string> names_;
  uint64_t limit_ = 0, next_ = 0;
};

// Any RGB-D frame source (room, 7-Scenes) as a rig without stereo or IR: measured depth instead.
class RgbdRigSource : public RigSource {
 public:
  explicit RgbdRigSource(std::unique_ptr<FrameSource> source) : source_(std::move(source)) {}
  std::string Describe() const override { return source_->Describe() + " (RGB-D rig)"; }
  PinholeCamera camera() const override { return source_->camera(); }
  double baseline_m() const override { return 0; }
  bool HasNext() const override { return source_->HasNext(); }
  Result<RigFrame> Next() override {
    Result<RgbdFrame> frame = source_->Next();
    if (!frame.ok()) return frame.status();
    RigFrame out;
    out.index = frame->frame_index;
    out.stamp_ns = frame->stamp_ns;
    out.camera = frame->camera;
    out.left_bgr = frame->colour_bgr;
    out.depth_m = frame->depth_m;
    out.T_W_C_truth = frame->T_W_C;
    return out;
  }

 private:
  const std::unique_ptr<FrameSource> source_;
};

}  // namespace

Result<std::unique_ptr<RigSource>> CreateRigSource(const proto::SourceOptions& options) {
  if (options.max_frames() < 0) {
    return Status(StatusCode::kInvalidArgument, "source max_frames must be ≥ 0 (0: all), got " +
                                                    std::to_string(options.max_frames()));
  }
  const auto max_frames = static_cast<uint64_t>(options.max_frames());
  if (options.first_frame() < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "source first_frame must be ≥ 0, got " + std::to_string(options.first_frame()));
  }
  const auto first_frame = static_cast<uint64_t>(options.first_frame());
  if (options.kind() == "street") {
    Result<sim::StreetSimOptions> street = StreetSimOptionsFrom(options);
    if (!street.ok()) return street.status();
    Result<std::unique_ptr<sim::StreetSimulator>> sim = sim::StreetSimulator::Create(*street);
    if (!sim.ok()) return sim.status();
    return std::unique_ptr<RigSource>(
        std::make_unique<StreetRigSource>(std::move(sim).value(), first_frame, max_frames));
  }
  if (options.kind() == "sim_dataset") {
    if (options.dataset_dir().empty()) {
      return Status(StatusCode::kInvalidArgument,
                    "sim_dataset source: dataset_dir must name a paintbrush-sim folder");
    }
    Result<std::unique_ptr<sim::SimDatasetReader>> reader =
        sim::SimDatasetReader::Open(options.dataset_dir());
    if (!reader.ok()) return reader.status();
    return std::unique_ptr<RigSource>(std::make_unique<DatasetRigSource>(
        std::move(reader).value(), options.dataset_dir(), first_frame, max_frames));
  }
  if (first_frame != 0) {
    return Status(StatusCode::kInvalidArgument,
                  "source first_frame applies to the street and sim_dataset rigs only");
  }
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  if (!source.ok()) return source.status();
  return std::unique_ptr<RigSource>(std::make_unique<RgbdRigSource>(std::move(source).value()));
}

}  // namespace paintbrush::client
