// A watchdog for tests of calls that could hang (an unbounded loop on hostile input): the call
// runs on its own thread, and if it has not returned in time the test process reports it and
// ends at once, since a hung thread can be neither joined nor stopped. CI then sees a failure,
// never a hang.
#pragma once

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <future>
#include <thread>
#include <type_traits>
#include <utility>

namespace paintbrush::testing {

template <typename F>
std::invoke_result_t<F> WithWatchdog(double seconds, const char* what, F fn) {
  std::packaged_task<std::invoke_result_t<F>()> task(std::move(fn));
  auto result = task.get_future();
  std::thread worker(std::move(task));
  if (result.wait_for(std::chrono::duration<double>(seconds)) != std::future_status::ready) {
    std::fprintf(stderr, "FAILED: %s did not return within %.0f s (hung)\n", what, seconds);
    std::fflush(stderr);
    std::_Exit(3);
  }
  worker.join();
  return result.get();
}

}  // namespace paintbrush::testing
