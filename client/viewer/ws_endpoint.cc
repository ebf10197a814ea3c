#include "client/viewer/ws_endpoint.h"

#include <map>
#include <mutex>
#include <thread>
#include <utility>

#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/server.hpp>

namespace paintbrush::viewer {

using WsServer = websocketpp::server<websocketpp::config::asio>;
using Handle = websocketpp::connection_hdl;

struct WsEndpoint::Impl {
  Handlers handlers;
  WsServer server;
  std::thread thread;
  std::mutex mutex;  // guards the two maps and next_id
  std::map<ConnectionId, Handle> handles;
  std::map<Handle, ConnectionId, std::owner_less<Handle>> ids;
  ConnectionId next_id = 1;

  ConnectionId IdOf(Handle handle) {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = ids.find(handle);
    return it != ids.end() ? it->second : 0;
  }
  void Install();
};

void WsEndpoint::Impl::Install() {
  server.set_http_handler([this](Handle h) {
    WsServer::connection_ptr con = server.get_con_from_hdl(h);
    const HttpReply reply = handlers.http(con->get_resource());
    con->set_body(reply.body);
    con->append_header("Content-Type", reply.content_type);
    con->append_header("Cache-Control", "no-store");
    con->set_status(static_cast<websocketpp::http::status_code::value>(reply.status));
  });
  server.set_open_handler([this](Handle h) {
    ConnectionId id;
    {
      std::lock_guard<std::mutex> lock(mutex);
      id = next_id++;
      handles[id] = h;
      ids[h] = id;
    }
    handlers.open(id);
  });
  server.set_close_handler([this](Handle h) {
    ConnectionId id = 0;
    {
      std::lock_guard<std::mutex> lock(mutex);
      auto it = ids.find(h);
      if (it == ids.end()) return;
      id = it->second;
      ids.erase(it);
      handles.erase(id);
    }
    handlers.close(id);
  });
  server.set_message_handler([this](Handle h, WsServer::message_ptr m) {
    handlers.message(IdOf(h), m->get_opcode() == websocketpp::frame::opcode::text,
                     m->get_payload());
  });
}

WsEndpoint::WsEndpoint(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

std::unique_ptr<WsEndpoint> WsEndpoint::Start(const std::string& address, int port,
                                              Handlers handlers, std::string* error) {
  auto impl = std::make_unique<Impl>();
  impl->handlers = std::move(handlers);
  try {
    impl->server.clear_access_channels(websocketpp::log::alevel::all);
    impl->server.clear_error_channels(websocketpp::log::elevel::all);
    impl->server.init_asio();
    impl->server.set_reuse_addr(true);
    impl->Install();
    std::error_code ec;
    const asio::ip::address ip = asio::ip::make_address(address, ec);
    if (ec) {
      *error = "bad address " + address;
      return nullptr;
    }
    impl->server.listen(asio::ip::tcp::endpoint(ip, static_cast<uint16_t>(port)), ec);
    if (!ec) impl->server.start_accept(ec);
    if (ec) {
      *error = "cannot listen on " + address + ":" + std::to_string(port) + ": " + ec.message();
      return nullptr;
    }
  } catch (const std::exception& e) {
    *error = std::string("web server: ") + e.what();
    return nullptr;
  }
  Impl* p = impl.get();
  p->thread = std::thread([p] {
    try {
      p->server.run();
    } catch (const std::exception&) {
      // A failure of the network loop ends the page, not the viewer.
    }
  });
  return std::unique_ptr<WsEndpoint>(new WsEndpoint(std::move(impl)));
}

WsEndpoint::~WsEndpoint() {
  std::error_code ignored;
  impl_->server.stop_listening(ignored);
  impl_->server.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

bool WsEndpoint::Send(ConnectionId connection, const std::string& payload, bool binary) {
  Handle handle;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    auto it = impl_->handles.find(connection);
    if (it == impl_->handles.end()) return false;
    handle = it->second;
  }
  std::error_code ec;
  impl_->server.send(handle, payload,
                     binary ? websocketpp::frame::opcode::binary : websocketpp::frame::opcode::text,
                     ec);
  return !ec;
}

}  // namespace paintbrush::viewer
