// paintbrush-client's built-in options: valid, and the source kind is the registry's default.
#include "client/client_options.h"

#include <gtest/gtest.h>

#include "client/sources/source_registry.h"

namespace paintbrush::client {
namespace {

TEST(ClientOptionsTest, DefaultsAreValidAndUseTheRegistrysDefaultKind) {
  const proto::ClientOptions options = DefaultClientOptions();
  EXPECT_TRUE(ValidateClientOptions(options).ok()) << ValidateClientOptions(options).ToString();
  EXPECT_EQ(options.source().kind(), sources::DefaultSourceKind());
}

TEST(ClientOptionsTest, UnknownSourceKindIsRefusedBeforeConnecting) {
  proto::ClientOptions options = DefaultClientOptions();
  options.mutable_source()->set_kind("webcam");
  const Status s = ValidateClientOptions(options);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("source.kind"), std::string::npos) << s.message();
  for (const sources::SourceKind& kind : sources::SourceKinds()) {
    EXPECT_NE(s.message().find(std::string(kind.name)), std::string::npos) << s.message();
  }
}

TEST(ClientOptionsTest, RobotsTakeScanSourcesAndOthersFrameSources) {
  proto::ClientOptions options = DefaultClientOptions();
  options.set_role("robot");
  options.mutable_source()->set_kind("office_lidar");
  EXPECT_TRUE(ValidateClientOptions(options).ok()) << ValidateClientOptions(options).ToString();
  options.mutable_source()->set_kind("pcap");
  EXPECT_TRUE(ValidateClientOptions(options).ok());
  options.mutable_source()->set_kind("street");  // a frame source: not for a robot
  Status s = ValidateClientOptions(options);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("office_lidar"), std::string::npos) << s.message();
  options.set_role("mapper");
  EXPECT_TRUE(ValidateClientOptions(options).ok());
  options.mutable_source()->set_kind("office_lidar");  // a scan source: only for a robot
  EXPECT_EQ(ValidateClientOptions(options).code(), StatusCode::kInvalidArgument);
  options.set_role("robot");
  options.mutable_source()->set_sensor_height_m(-1);
  s = ValidateClientOptions(options);
  EXPECT_NE(s.message().find("source.sensor_height_m"), std::string::npos) << s.message();
}

TEST(ClientOptionsTest, ViewSizeIsBothDimensionsOrNeither) {
  proto::ClientOptions options = DefaultClientOptions();
  options.set_view_width(320);
  options.set_view_height(240);
  EXPECT_TRUE(ValidateClientOptions(options).ok()) << ValidateClientOptions(options).ToString();
  options.set_view_height(0);
  const Status s = ValidateClientOptions(options);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("view_width"), std::string::npos) << s.message();
  options.set_view_height(-240);
  EXPECT_EQ(ValidateClientOptions(options).code(), StatusCode::kInvalidArgument);
  options.set_view_width(0);
  options.set_view_height(0);
  EXPECT_TRUE(ValidateClientOptions(options).ok());
}

}  // namespace
}  // namespace paintbrush::client
