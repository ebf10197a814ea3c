// A fresh folder under the system temp dir for one test, removed afterwards.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace paintbrush::testing {

// NOT thread safe (one per test).
class TempDir {
 public:
  // `prefix` names the test in the folder's name.
  explicit TempDir(const std::string& prefix) {
    namespace fs = std::filesystem;
    path_ = (fs::temp_directory_path() /
             (prefix + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++)))
                .string();
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  static inline int counter_ = 0;
  std::string path_;
};

}  // namespace paintbrush::testing
