#include "tests/bench/glasses_walk.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "client/glasses_pipeline.h"
#include "client/sim/street_simulator.h"
#include "client/sources/frame_source.h"
#include "tests/bench/suite.h"

namespace paintbrush::bench {
namespace {

namespace fs = std::filesystem;
namespace sim = client::sim;

// Bumped when what the cache holds or how it is written changes.
constexpr int kFormatVersion = 1;

// The pipeline's floating-point results differ between instruction sets (fused multiply-adds,
// vector widths), so a native and a portable build keep separate caches; sharing one, each would
// find the other's stale and rebuild it while the other reads it.
constexpr const char* kIsaSuffix =
#if defined(__AVX512F__)
    "_avx512"
#elif defined(__AVX2__) && defined(__FMA__)
    "_avx2fma"
#elif defined(__AVX2__)
    "_avx2"
#else
    ""
#endif
    ;

std::string CacheRoot() {
  if (const char* dir = std::getenv("PAINTBRUSH_STREET_CACHE"); dir != nullptr && *dir != 0) {
    return dir;
  }
  const char* home = std::getenv("HOME");
  return std::string(home != nullptr ? home : "/tmp") + "/.cache/paintbrush";
}

// Float images go into PNG losslessly as their bytes (4 channels of 8 bits).
bool WriteFloatPng(const std::string& path, const cv::Mat& image) {
  const cv::Mat bytes(image.rows, image.cols, CV_8UC4, const_cast<uchar*>(image.ptr()));
  return cv::imwrite(path, bytes, {cv::IMWRITE_PNG_COMPRESSION, 1});
}

Result<cv::Mat> ReadFloatPng(const std::string& path) {
  const cv::Mat bytes = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (bytes.empty() || bytes.type() != CV_8UC4) {
    return Status(StatusCode::kUnparsablePayload, "cannot read float image " + path);
  }
  cv::Mat image(bytes.rows, bytes.cols, CV_32FC1);
  std::memcpy(image.ptr(), bytes.ptr(), image.total() * image.elemSize());
  return image;
}

Result<cv::Mat> ReadPng(const std::string& path, int type) {
  cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (image.empty() || image.type() != type) {
    return Status(StatusCode::kUnparsablePayload, "cannot read image " + path);
  }
  return image;
}

std::string PoseText(const Eigen::Isometry3d& T) {
  std::string text;
  char number[32];
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(number, sizeof(number), " %.17g", T.matrix()(r, c));
      text += number;
    }
  }
  return text;
}

bool ReadPose(std::istream& in, Eigen::Isometry3d* T) {
  T->setIdentity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      if (!(in >> T->matrix()(r, c))) return false;
    }
  }
  return true;
}

// One frame's line of poses.txt: index, lost, walked, true pose, VO pose (3×4, row-major).
std::string PoseLine(int i, bool lost, double walked, const Eigen::Isometry3d& truth,
                     const Eigen::Isometry3d& estimate) {
  char head[64];
  std::snprintf(head, sizeof(head), "%d %d %.17g", i, lost ? 1 : 0, walked);
  return head + PoseText(truth) + PoseText(estimate) + "\n";
}

}  // namespace

struct GlassesWalk::Impl {
  sim::StreetSimOptions sim_options;
  std::unique_ptr<sim::StreetSimulator> simulator;
  std::string dir;

  std::string Key(int frames) const {
    const sim::RigOptions& rig = sim_options.rig;
    std::ostringstream key;
    key << "format " << kFormatVersion << " seed " << sim_options.seed << " size " << rig.width
        << "x" << rig.height << " focal " << rig.focal_px << " baseline " << rig.baseline_m
        << " rate " << sim_options.rate_hz << " frames " << frames << " truth_every " << kTruthEvery
        << " pipeline defaults\n";
    return key.str();
  }
  std::string FramePath(int i, const char* what) const {
    char name[64];
    std::snprintf(name, sizeof(name), "/%06d_%s.png", i, what);
    return dir + name;
  }

  client::sources::Frame RigFrame(uint64_t i, sim::SimFrame* sim_frame) const {
    *sim_frame = simulator->Frame(i);
    return client::sources::FromSimFrame(
        *sim_frame, [this](uint32_t id) { return simulator->world().ClassName(id); });
  }

  // Runs the pipeline over frames [0, frames); `write` gets each frame's output.
  template <typename Write>
  Status Run(int frames, const Write& write) const {
    Result<std::unique_ptr<client::GlassesPipeline>> pipeline = client::GlassesPipeline::Create(
        simulator->rig().camera(), simulator->options().rig.baseline_m);
    if (!pipeline.ok()) return pipeline.status();
    sim::SimFrame next_sim;
    std::future<client::sources::Frame> next =
        std::async(std::launch::async, [&] { return RigFrame(0, &next_sim); });
    for (int i = 0; i < frames; ++i) {
      client::sources::Frame rig = next.get();
      const sim::SimFrame sim_frame = next_sim;
      if (i + 1 < frames) {
        next = std::async(std::launch::async,
                          [&, i] { return RigFrame(static_cast<uint64_t>(i) + 1, &next_sim); });
      }
      Result<client::GlassesOutput> out = (*pipeline)->Process(rig);
      if (!out.ok()) return Status(out.status().code(), "pipeline: " + out.status().message());
      if (Status s = write(i, sim_frame, *out); !s.ok()) return s;
    }
    return Status::Ok();
  }

  // Computes the whole walk into dir (the key file last, so that an interrupted run is redone).
  Status Build(int frames) const {
    std::error_code ec;
    fs::remove_all(dir, ec);
    fs::create_directories(dir, ec);
    if (ec) return {StatusCode::kInternal, "cannot create " + dir + ": " + ec.message()};
    std::ofstream poses(dir + "/poses.txt");
    double walked = 0;
    Eigen::Vector3d last = Eigen::Vector3d::Zero();
    const Status status =
        Run(frames, [&](int i, const sim::SimFrame& sim_frame, const client::GlassesOutput& out) {
          if (i > 0) walked += (sim_frame.T_W_C.translation() - last).norm();
          last = sim_frame.T_W_C.translation();
          bool ok = WriteFloatPng(FramePath(i, "depth"), out.frame.depth_m) &&
                    cv::imwrite(FramePath(i, "colour"), out.frame.colour_bgr,
                                {cv::IMWRITE_PNG_COMPRESSION, 1});
          if (i % kTruthEvery == 0) {
            ok = ok && WriteFloatPng(FramePath(i, "truth_depth"), sim_frame.depth_m) &&
                 cv::imwrite(FramePath(i, "truth_class"), sim_frame.class_id);
          }
          poses << PoseLine(i, out.vo.lost, walked, sim_frame.T_W_C, out.vo.T_W_C);
          if (!ok || !poses) return Status(StatusCode::kInternal, "cannot write into " + dir);
          if (i % 100 == 0) {
            Progress("glasses walk: frame %d/%d computed, %.0f m\n", i, frames, walked);
          }
          return Status::Ok();
        });
    if (!status.ok()) return status;
    poses.close();
    std::ofstream key(dir + "/key.txt");
    key << Key(frames);
    return key ? Status::Ok() : Status(StatusCode::kInternal, "cannot write " + dir + "/key.txt");
  }

  // True when the key matches and the first frames, recomputed, match the cache bit for bit.
  bool Current(int frames, const std::vector<Eigen::Isometry3d>& estimated) const {
    std::ifstream key_file(dir + "/key.txt");
    std::stringstream key;
    key << key_file.rdbuf();
    if (!key_file || key.str() != Key(frames)) return false;
    bool same = true;
    const int check = std::min(frames, kSpotCheckFrames);
    const Status status =
        Run(check, [&](int i, const sim::SimFrame&, const client::GlassesOutput& out) {
          Result<cv::Mat> cached = ReadFloatPng(FramePath(i, "depth"));
          same = same && cached.ok() && cached->size() == out.frame.depth_m.size() &&
                 std::memcmp(cached->ptr(), out.frame.depth_m.ptr(),
                             cached->total() * sizeof(float)) == 0 &&
                 PoseText(estimated[i]) == PoseText(out.vo.T_W_C);
          return Status::Ok();
        });
    return status.ok() && same;
  }
};

GlassesWalk::GlassesWalk(int frames, std::unique_ptr<Impl> impl)
    : frames_(frames), impl_(std::move(impl)) {}
GlassesWalk::~GlassesWalk() = default;

Result<std::unique_ptr<GlassesWalk>> GlassesWalk::Open(uint32_t seed, int frames) {
  auto impl = std::make_unique<Impl>();
  impl->sim_options.seed = seed;
  Result<std::unique_ptr<sim::StreetSimulator>> simulator =
      sim::StreetSimulator::Create(impl->sim_options);
  if (!simulator.ok()) return simulator.status();
  impl->simulator = std::move(simulator).value();
  const sim::RigOptions& rig = impl->sim_options.rig;
  impl->dir = CacheRoot() + "/street_walk_seed" + std::to_string(seed) + "_" +
              std::to_string(rig.width) + "x" + std::to_string(rig.height) + "_" +
              std::to_string(frames) + kIsaSuffix;
  std::unique_ptr<GlassesWalk> walk(new GlassesWalk(frames, std::move(impl)));
  walk->describe_ = "street seed " + std::to_string(seed) + ", " + std::to_string(frames) +
                    " frames through the glasses pipeline, cached in " + walk->impl_->dir;
  const bool loaded = walk->Load().ok();
  if (!loaded || !walk->impl_->Current(frames, walk->estimated_)) {
    Progress("glasses walk: computing %s\n", walk->describe_.c_str());
    if (Status s = walk->impl_->Build(frames); !s.ok()) return s;
    if (Status s = walk->Load(); !s.ok()) return s;
  }
  return walk;
}

Status GlassesWalk::Load() {
  std::ifstream in(impl_->dir + "/poses.txt");
  estimated_.assign(frames_, Eigen::Isometry3d::Identity());
  truth_ = estimated_;
  walked_.assign(frames_, 0.0);
  lost_.assign(frames_, false);
  for (int k = 0; k < frames_; ++k) {
    int i = -1, lost = 0;
    double walked = 0;
    Eigen::Isometry3d truth, estimate;
    if (!(in >> i >> lost >> walked) || i != k || !ReadPose(in, &truth) ||
        !ReadPose(in, &estimate)) {
      return {StatusCode::kUnparsablePayload,
              impl_->dir + "/poses.txt: frame " + std::to_string(k)};
    }
    lost_[k] = lost != 0;
    walked_[k] = walked;
    truth_[k] = truth;
    estimated_[k] = estimate;
  }
  return Status::Ok();
}

Result<GlassesWalkFrame> GlassesWalk::Frame(int i) const {
  GlassesWalkFrame out;
  Result<cv::Mat> depth = ReadFloatPng(impl_->FramePath(i, "depth"));
  if (!depth.ok()) return depth.status();
  Result<cv::Mat> colour = ReadPng(impl_->FramePath(i, "colour"), CV_8UC3);
  if (!colour.ok()) return colour.status();
  out.frame.frame_index = static_cast<uint64_t>(i);
  out.frame.stamp_ns = impl_->simulator->FrameStampNs(static_cast<uint64_t>(i));
  out.frame.camera = impl_->simulator->rig().camera();
  out.frame.T_W_C = estimated_[i];
  out.frame.depth_m = *depth;
  out.frame.colour_bgr = *colour;
  out.lost = lost_[i];
  out.T_W_C_truth = truth_[i];
  out.walked_m = walked_[i];
  if (i % kTruthEvery == 0) {
    Result<cv::Mat> truth_depth = ReadFloatPng(impl_->FramePath(i, "truth_depth"));
    if (!truth_depth.ok()) return truth_depth.status();
    Result<cv::Mat> truth_class = ReadPng(impl_->FramePath(i, "truth_class"), CV_8UC1);
    if (!truth_class.ok()) return truth_class.status();
    out.truth_depth_m = *truth_depth;
    out.truth_class = *truth_class;
  }
  return out;
}

double GlassesWalk::baseline_m() const { return impl_->sim_options.rig.baseline_m; }

double GlassesWalk::depth_sigma_per_m2() const {
  return kGlassesDisparitySigmaPx /
         (impl_->sim_options.rig.focal_px * impl_->sim_options.rig.baseline_m);
}

std::string GlassesWalk::ClassName(uint32_t class_id) const {
  return impl_->simulator->world().ClassName(class_id);
}

}  // namespace paintbrush::bench
