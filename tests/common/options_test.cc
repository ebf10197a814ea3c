// Options files: proto text merged over defaults; unknown fields name themselves and the file.
#include "common/options.h"

#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>

#include "proto/client_options.pb.h"
#include "proto/server_options.pb.h"
#include "proto/sim_options.pb.h"

namespace paintbrush {
namespace {

std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(OptionsTest, UnknownFieldNamesFieldAndFile) {
  const std::string path =
      WriteTemp("bad_server.pbtxt", "map {\n  voxel_size_m: 0.05\n  voxel_sise: 3\n}\n");
  proto::ServerOptions options;
  const Status s = MergeOptionsFile(path, &options);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("voxel_sise"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(path + ":3:"), std::string::npos) << s.message();
}

TEST(OptionsTest, FileValuesOverrideDefaultsAndKeepTheRest) {
  proto::ServerOptions options;
  options.mutable_map()->set_voxel_size_m(0.04);
  options.mutable_map()->set_max_depth_m(20);
  const std::string path = WriteTemp("partial.pbtxt", "map { voxel_size_m: 0.02 }  # comment\n");
  ASSERT_TRUE(MergeOptionsFile(path, &options).ok());
  EXPECT_DOUBLE_EQ(options.map().voxel_size_m(), 0.02);
  EXPECT_DOUBLE_EQ(options.map().max_depth_m(), 20);
}

TEST(OptionsTest, SyntaxErrorsAndMissingFilesAreReported) {
  proto::ClientOptions options;
  Status s = MergeOptionsFile(WriteTemp("broken.pbtxt", "client_id: \n"), &options);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("broken.pbtxt:"), std::string::npos) << s.message();
  s = MergeOptionsFile("/nonexistent/client.pbtxt", &options);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find("/nonexistent/client.pbtxt"), std::string::npos);
}

TEST(OptionsTest, DeployFilesParse) {
  proto::ServerOptions server;
  EXPECT_TRUE(
      MergeOptionsFile(std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/server.pbtxt", &server).ok());
  EXPECT_DOUBLE_EQ(server.map().voxel_size_m(), 0.04);
  proto::ClientOptions client;
  EXPECT_TRUE(
      MergeOptionsFile(std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/client.pbtxt", &client).ok());
  // The kind is left to the source registry's default (client/sources/source_registry.h).
  EXPECT_TRUE(client.source().kind().empty());
  EXPECT_EQ(client.source().depth(), "truth");
  proto::SimOptions sim;
  EXPECT_TRUE(
      MergeOptionsFile(std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/sim.pbtxt", &sim).ok());
  EXPECT_EQ(sim.world(), "street");
  EXPECT_DOUBLE_EQ(sim.lidar().azimuth_step_deg(), 0.2);
}

}  // namespace
}  // namespace paintbrush
