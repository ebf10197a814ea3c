#pragma once

namespace paintbrush {

// How many times slower than a plain build this build runs: 1, or more under a sanitizer
// (PAINTBRUSH_TIME_SCALE, set by the top-level CMakeLists.txt). Liveliness leases stretch by it, so
// that a process the sanitizer slows down is not taken for a vanished one, and so do the tests'
// waits.
#ifdef PAINTBRUSH_TIME_SCALE
inline constexpr double kBuildTimeScale = PAINTBRUSH_TIME_SCALE;
#else
inline constexpr double kBuildTimeScale = 1.0;
#endif

}  // namespace paintbrush
