// The viewer's web page: an HTTP + WebSocket server (websocketpp on standalone Asio) on one
// port, loopback by default. It serves the page (client/viewer/web/) and its JavaScript from
// node_modules (three.js, its DRACOLoader and Draco's decoder; no CDN), and streams every block
// to each open page as it changes, nearest to the camera target first. A page reports the block
// count it holds; any other message from a page is refused and counted.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Geometry>

#include <Eigen/Core>

#include "client/viewer/map_subscriber.h"
#include "common/status.h"

namespace paintbrush::viewer {

struct WebServerOptions {
  std::string address = "127.0.0.1";  // interface to listen on (loopback: this machine only)
  int port = 8080;
  std::string web_root;             // client/viewer/web (index.html, viewer.js, node_modules/)
  size_t max_blocks_per_tick = 64;  // blocks sent to one page per 50 ms
  // The camera the page starts with (world frame, z up), as the viewer's perspective PNG has it.
  Eigen::Vector3d eye_W = Eigen::Vector3d(-5, -5, 5);
  Eigen::Vector3d target_W = Eigen::Vector3d::Zero();
  double fov_y_deg = 60;
};

// A member of the session as the page draws it: where its camera is and what it sees.
struct MemberView {
  std::string client_id;
  std::string role;  // "mapper", "pose-only", "viewer"
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  double fov_x_deg = 60, fov_y_deg = 45;
};

struct WebServerStats {
  uint64_t pages_opened = 0;
  uint64_t blocks_sent = 0;
  uint64_t bytes_sent = 0;
  uint64_t malformed_messages = 0;  // page messages refused
  int64_t page_blocks = -1;         // the block count the newest report gave (-1: none yet)
};

// Thread safe. Owns the server thread and the pushing thread; the destructor stops both.
class WebServer {
 public:
  // Listens on options.address:port; UNAVAILABLE when it cannot.
  static Result<std::unique_ptr<WebServer>> Start(const WebServerOptions& options,
                                                  const MapSubscriber* map);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  // Points the pages' camera at a new view (e.g. the overview of a grown map).
  void SetCamera(const Eigen::Vector3d& eye_W, const Eigen::Vector3d& target_W);
  // Sends the members' cameras to every page (drawn as positions and view frusta; a page may
  // follow one).
  void SetMembers(const std::vector<MemberView>& members);
  WebServerStats Stats() const;
  int port() const;

 private:
  struct Impl;  // websocketpp and Asio stay in web_server.cc
  explicit WebServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The one message a page sends, {"type":"report","blocks":N}: N, or nullopt-like -1 when the text
// is anything else (then it is refused).
int64_t ParsePageReport(const std::string& text);

}  // namespace paintbrush::viewer
