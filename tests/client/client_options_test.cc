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

}  // namespace
}  // namespace paintbrush::client
