#pragma once

// The size of the heavy tests' workloads. Tests that are mostly arithmetic (fusing and raycasting
// hundreds of frames, rendering many seeds) run many times slower under a sanitizer, where
// the point is to run every code path, not the full-size scene. With
// PAINTBRUSH_SMALL_TEST_WORKLOADS (on by default in the sanitizer presets) they check the same
// outcomes on a smaller workload: fewer frames, poses or seeds, or a smaller camera with the same
// field of view.
namespace paintbrush::testing {

#if defined(PAINTBRUSH_SMALL_TEST_WORKLOADS) && PAINTBRUSH_SMALL_TEST_WORKLOADS
inline constexpr bool kSmallWorkloads = true;
#else
inline constexpr bool kSmallWorkloads = false;
#endif

// `full` in a plain build, `small` with small workloads.
template <typename T>
constexpr T Workload(T full, T small) {
  return kSmallWorkloads ? small : full;
}

}  // namespace paintbrush::testing
