#include "client/viewer/web_server.h"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>

#include "client/viewer/ws_endpoint.h"

namespace paintbrush::viewer {
namespace {

using ConnectionId = WsEndpoint::ConnectionId;

constexpr auto kPushPeriod = std::chrono::milliseconds(50);

// URL prefixes and where they are served from (relative to the web root). Anything else is 404.
struct Route {
  const char* prefix;
  const char* folder;
};
constexpr Route kRoutes[] = {
    {"/three/", "node_modules/three/"},
    {"/draco3d/", "node_modules/draco3d/"},
    {"/", ""},
};

const char* ContentType(const std::string& path) {
  const auto ends = [&](const char* suffix) {
    const size_t n = std::strlen(suffix);
    return path.size() >= n && path.compare(path.size() - n, n, suffix) == 0;
  };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".js")) return "text/javascript; charset=utf-8";
  if (ends(".wasm")) return "application/wasm";
  if (ends(".css")) return "text/css";
  return "application/octet-stream";
}

// The block's wire form: a 4-byte little-endian header length, the JSON header, the Draco bytes.
std::string BlockMessage(const WireBlock& b) {
  const std::string header =
      "{\"bx\":" + std::to_string(b.block.x()) + ",\"by\":" + std::to_string(b.block.y()) +
      ",\"bz\":" + std::to_string(b.block.z()) + ",\"v\":" + std::to_string(b.map_version) +
      ",\"lod\":" + std::to_string(b.lod) + "}";
  std::string out(4, '\0');
  const auto n = static_cast<uint32_t>(header.size());
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + header + b.draco;
}

// A JSON string literal (ids are printable, but may hold quotes and backslashes).
std::string JsonString(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string Vector(const Eigen::Vector3d& v) {
  char text[96];
  std::snprintf(text, sizeof(text), "[%.4f,%.4f,%.4f]", v.x(), v.y(), v.z());
  return text;
}

}  // namespace

int64_t ParsePageReport(const std::string& text) {
  static const std::string kPrefix = "{\"type\":\"report\",\"blocks\":";
  if (text.size() > 64 || text.compare(0, kPrefix.size(), kPrefix) != 0 || text.back() != '}')
    return -1;
  const std::string digits = text.substr(kPrefix.size(), text.size() - kPrefix.size() - 1);
  if (digits.empty() || digits.size() > 9) return -1;
  for (char c : digits) {
    if (c < '0' || c > '9') return -1;
  }
  return std::stoll(digits);
}

struct WebServer::Impl {
  WebServerOptions options;
  const MapSubscriber* map = nullptr;
  std::unique_ptr<WsEndpoint> endpoint;
  std::thread push_thread;
  std::atomic<bool> stop{false};

  mutable std::mutex mutex;  // guards pages, stats and options' camera
  std::map<ConnectionId, SentVersions> pages;
  WebServerStats stats;

  HttpReply ServeHttp(const std::string& resource) const;
  void OnOpen(ConnectionId page);
  void OnMessage(ConnectionId page, bool text, const std::string& payload);
  std::string CameraMessage() const;  // caller holds mutex
  void PushLoop();
  void Push(ConnectionId page, SentVersions* sent);  // caller holds mutex
};

HttpReply WebServer::Impl::ServeHttp(const std::string& resource) const {
  std::string path = resource.substr(0, resource.find('?'));
  if (path == "/") path = "/index.html";
  if (path.find("..") != std::string::npos) return {403, "text/plain", "forbidden\n"};
  for (const Route& route : kRoutes) {
    const std::string prefix = route.prefix;
    if (path.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string file = options.web_root + "/" + route.folder + path.substr(prefix.size());
    std::ifstream in(file, std::ios::binary);
    if (!in) break;
    std::stringstream body;
    body << in.rdbuf();
    return {200, ContentType(file), body.str()};
  }
  return {404, "text/plain", "not found\n"};
}

std::string WebServer::Impl::CameraMessage() const {
  return "{\"type\":\"camera\",\"eye\":" + Vector(options.eye_W) +
         ",\"target\":" + Vector(options.target_W) +
         ",\"fov_y_deg\":" + std::to_string(options.fov_y_deg) + "}";
}

void WebServer::Impl::OnOpen(ConnectionId page) {
  std::lock_guard lock(mutex);
  pages[page];
  ++stats.pages_opened;
  endpoint->Send(page, CameraMessage(), false);
}

void WebServer::Impl::OnMessage(ConnectionId page, bool text, const std::string& payload) {
  const int64_t blocks = text ? ParsePageReport(payload) : -1;
  std::lock_guard lock(mutex);
  if (blocks < 0) {
    ++stats.malformed_messages;
    endpoint->Send(
        page, "{\"type\":\"refused\",\"count\":" + std::to_string(stats.malformed_messages) + "}",
        false);
    return;
  }
  stats.page_blocks = blocks;
}

void WebServer::Impl::Push(ConnectionId page, SentVersions* sent) {
  const Eigen::Vector3f near_W = options.target_W.cast<float>();
  for (const WireBlock& block : map->ChangedSince(*sent, options.max_blocks_per_tick, near_W)) {
    const std::string message = BlockMessage(block);
    if (!endpoint->Send(page, message, true)) return;
    if (block.draco.empty()) {
      sent->erase(block.block);
    } else {
      (*sent)[block.block] = block.map_version;
    }
    ++stats.blocks_sent;
    stats.bytes_sent += message.size();
  }
}

void WebServer::Impl::PushLoop() {
  while (!stop) {
    std::this_thread::sleep_for(kPushPeriod);
    std::lock_guard lock(mutex);
    for (auto& [page, sent] : pages) Push(page, &sent);
  }
}

WebServer::WebServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Result<std::unique_ptr<WebServer>> WebServer::Start(const WebServerOptions& options,
                                                    const MapSubscriber* map) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->map = map;
  Impl* p = impl.get();
  WsEndpoint::Handlers handlers;
  handlers.http = [p](const std::string& resource) { return p->ServeHttp(resource); };
  handlers.open = [p](ConnectionId page) { p->OnOpen(page); };
  handlers.close = [p](ConnectionId page) {
    std::lock_guard lock(p->mutex);
    p->pages.erase(page);
  };
  handlers.message = [p](ConnectionId page, bool text, const std::string& payload) {
    p->OnMessage(page, text, payload);
  };
  std::string error;
  p->endpoint = WsEndpoint::Start(options.address, options.port, std::move(handlers), &error);
  if (!p->endpoint) return Status(StatusCode::kUnavailable, error);
  p->push_thread = std::thread([p] { p->PushLoop(); });
  return std::unique_ptr<WebServer>(new WebServer(std::move(impl)));
}

WebServer::~WebServer() {
  impl_->stop = true;
  if (impl_->push_thread.joinable()) impl_->push_thread.join();
  impl_->endpoint.reset();  // stops the network thread before the state its handlers use goes
}

void WebServer::SetCamera(const Eigen::Vector3d& eye_W, const Eigen::Vector3d& target_W) {
  std::lock_guard lock(impl_->mutex);
  impl_->options.eye_W = eye_W;
  impl_->options.target_W = target_W;
  for (const auto& [page, sent] : impl_->pages) {
    impl_->endpoint->Send(page, impl_->CameraMessage(), false);
  }
}

void WebServer::SetMembers(const std::vector<MemberView>& members) {
  std::string message = "{\"type\":\"members\",\"members\":[";
  for (size_t i = 0; i < members.size(); ++i) {
    const MemberView& m = members[i];
    const Eigen::Vector3d eye = m.T_W_C.translation(), forward = m.T_W_C.linear().col(2),
                          down = m.T_W_C.linear().col(1);
    char fov[64];
    std::snprintf(fov, sizeof(fov), "%.2f,\"fov_y_deg\":%.2f", m.fov_x_deg, m.fov_y_deg);
    message += std::string(i ? "," : "") + "{\"id\":" + JsonString(m.client_id) +
               ",\"role\":" + JsonString(m.role) + ",\"eye\":" + Vector(eye) +
               ",\"forward\":" + Vector(forward) + ",\"down\":" + Vector(down) +
               ",\"fov_x_deg\":" + fov + "}";
  }
  message += "]}";
  std::lock_guard lock(impl_->mutex);
  for (const auto& [page, sent] : impl_->pages) impl_->endpoint->Send(page, message, false);
}

WebServerStats WebServer::Stats() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->stats;
}

int WebServer::port() const { return impl_->options.port; }

}  // namespace paintbrush::viewer
