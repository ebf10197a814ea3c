// MapServiceInterface in process: a client's view of a MapServer in the same process (tools,
// tests, and later a backpack that is also a pair of glasses).
#pragma once

#include "common/transport/map_service.h"
#include "server/map_server.h"

namespace paintbrush::server {

// Thread safe (MapServer is).
class LocalMapService : public MapServiceInterface {
 public:
  // `server` is not owned and must outlive this.
  LocalMapService(MapServer* server, ClientKey who) : server_(server), who_(std::move(who)) {}

  FrameReply SubmitFrame(const proto::DepthFrame& frame) override {
    return server_->SubmitFrame(who_, frame);
  }
  Result<proto::RaycastView> RequestView(const proto::ViewRequest& request) override {
    return server_->RenderView(who_, request);
  }
  Result<proto::ServerStats> GetStats() override { return server_->Stats(); }
  Status SendCommand(const proto::Command& command) override {
    return server_->ApplyCommand(who_, command);
  }

 private:
  MapServer* const server_;
  const ClientKey who_;
};

}  // namespace paintbrush::server
