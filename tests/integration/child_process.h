// A real child process for integration tests: started with posix_spawn, output to files, and
// stopped (SIGTERM, then SIGKILL) when the object goes away.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "common/build_time_scale.h"

namespace paintbrush::testing {

// How much slower than a plain build this one runs (1, or more under a sanitizer). Every wait for
// a child process scales by it: a timeout says how long is too long.
inline constexpr double kTimeScale = kBuildTimeScale;

inline std::string BinaryPath(const std::string& name) {
  return std::string(PAINTBRUSH_BINARY_DIR) + "/bin/" + name;
}

// NOT thread safe.
class ChildProcess {
 public:
  // Starts `args[0]` with `args`; stdout and stderr go to `log_path`.
  ChildProcess(const std::vector<std::string>& args, const std::string& log_path)
      : log_path_(log_path) {
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    std::vector<char*> argv;
    argv.reserve(args.size() + 1);
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&actions);
  }
  ~ChildProcess() { Stop(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  bool started() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }

  // Waits for the exit, up to `timeout_s` times kTimeScale; nullopt on timeout. The exit code, or
  // 128 + signal.
  std::optional<int> Wait(double timeout_s) {
    if (exit_code_) return exit_code_;
    if (pid_ <= 0) return std::nullopt;
    const auto deadline =
        std::chrono::steady_clock::now() +
        std::chrono::milliseconds(static_cast<int>(timeout_s * kTimeScale * 1000));
    while (true) {
      int status = 0;
      const pid_t done = waitpid(pid_, &status, WNOHANG);
      if (done == pid_) {
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return exit_code_;
      }
      if (std::chrono::steady_clock::now() >= deadline) return std::nullopt;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }

  // Sends `signal_number` (SIGKILL: a crash without goodbye) to a running child.
  void Signal(int signal_number) {
    if (pid_ > 0 && !exit_code_) kill(pid_, signal_number);
  }

  // SIGTERM, up to 10 s for a clean exit, then SIGKILL. Returns the exit code.
  std::optional<int> Stop() {
    if (pid_ <= 0 || exit_code_) return exit_code_;
    kill(pid_, SIGTERM);
    if (auto code = Wait(10.0)) return code;
    kill(pid_, SIGKILL);
    return Wait(5.0);
  }

  std::string Log() const {
    std::ifstream in(log_path_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }

 private:
  const std::string log_path_;
  pid_t pid_ = -1;
  std::optional<int> exit_code_;
};

}  // namespace paintbrush::testing
