// Tests on the shared recordings (the data root, PAINTBRUSH_DATA; common/options.h's DataPath):
// a test skips, saying where it looked, when its recording is not there (a clone outside /work).
#pragma once

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "common/options.h"

// Declares `var`, the path of `relative` under the data root, and skips the test when nothing is
// there. `what` names the recording in the skip message.
#define PAINTBRUSH_SKIP_WITHOUT_RECORDING(var, relative, what)                    \
  const std::string var = ::paintbrush::DataPath(relative);                       \
  if (!std::filesystem::exists(var)) {                                            \
    GTEST_SKIP() << "no " << (what) << " at " << var << " (set PAINTBRUSH_DATA)"; \
  }

// The recordings of ../shared/data/README.md: the VLP-16 capture, the 7-Scenes chess frames, the
// Middlebury pairs and OpenCV's chessboard pairs (their list).
#define SKIP_WITHOUT_VLP16(var) \
  PAINTBRUSH_SKIP_WITHOUT_RECORDING(var, "lidar/vlp16-outdoor.pcap", "VLP-16 capture")
#define SKIP_WITHOUT_CHESS(var) \
  PAINTBRUSH_SKIP_WITHOUT_RECORDING(var, "rgbd/7scenes-chess-50", "7-Scenes recording")
#define SKIP_WITHOUT_MIDDLEBURY(var) \
  PAINTBRUSH_SKIP_WITHOUT_RECORDING(var, "stereo/middlebury", "Middlebury pairs")
#define SKIP_WITHOUT_CHESSBOARDS(var) \
  PAINTBRUSH_SKIP_WITHOUT_RECORDING(var, "calib/stereo_calib/stereo_calib.xml", "chessboard pairs")
