// One HTTP + WebSocket port, websocketpp on standalone Asio behind a plain interface. Debian's
// websocketpp 0.8 does not compile as C++20, so ws_endpoint.cc alone is built as C++17 and this
// header holds only C++17 (no project headers).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace paintbrush::viewer {

struct HttpReply {
  int status = 404;
  std::string content_type = "text/plain";
  std::string body;
};

// Thread safe: Send may be called from any thread. Owns the network thread, which runs the
// handlers; the destructor stops and joins it.
class WsEndpoint {
 public:
  using ConnectionId = uint64_t;
  struct Handlers {
    std::function<HttpReply(const std::string& resource)> http;  // a plain HTTP GET
    std::function<void(ConnectionId)> open, close;               // a WebSocket opened, closed
    std::function<void(ConnectionId, bool text, const std::string& payload)> message;
  };

  // Listens on address:port; null with *error set when it cannot.
  static std::unique_ptr<WsEndpoint> Start(const std::string& address, int port, Handlers handlers,
                                           std::string* error);
  ~WsEndpoint();
  WsEndpoint(const WsEndpoint&) = delete;
  WsEndpoint& operator=(const WsEndpoint&) = delete;

  // Queues a message to one WebSocket; false when it is closed.
  bool Send(ConnectionId connection, const std::string& payload, bool binary);

 private:
  struct Impl;
  explicit WsEndpoint(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace paintbrush::viewer
