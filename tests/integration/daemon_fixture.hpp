#pragma once
// The real daemon in-process on 127.0.0.1:<ephemeral> and the clients the integration tests drive
// it with: HTTP through llm::http_fetch (a Beast client), raw TCP, a Beast WebSocket reader, the
// demo dataset simulated once per test binary. Shared by test_daemon.cpp and test_live_sources.cpp.
#include <gtest/gtest.h>

#include <strings.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <thread>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include "llmaterial/daemon/server.hpp"
#include "llmaterial/daemon/settings.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/sim/demo_dataset.hpp"

namespace llmaterial_test {

namespace fs = std::filesystem;
namespace net = boost::asio;
namespace beast = boost::beast;
using nlohmann::json;
using namespace llmaterial;


struct temp_dir {
  fs::path path;
  temp_dir() {
    char tmpl[] = "/tmp/llmaterial-daemon-test-XXXXXX";
    path = mkdtemp(tmpl);
  }
  ~temp_dir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

inline std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

/// multipart/form-data as a browser or curl sends it.
struct form {
  std::string boundary = "----llmaterialTestBoundary7MA4YWxkTrZu0gW";
  std::string body;
  form& file(const std::string& name, const std::string& filename, const std::string& data) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name + "\"; filename=\"" + filename +
            "\"\r\nContent-Type: application/octet-stream\r\n\r\n" + data + "\r\n";
    return *this;
  }
  form& field(const std::string& name, const std::string& value) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name + "\"\r\n\r\n" + value + "\r\n";
    return *this;
  }
  std::string done() const { return body + "--" + boundary + "--\r\n"; }
  std::string content_type() const { return "multipart/form-data; boundary=" + boundary; }
};

struct reply {
  int status = 0;
  json body;
  std::string raw;
  std::vector<std::pair<std::string, std::string>> headers;
  std::string header(const std::string& name) const {
    for (const auto& [k, v] : headers)
      if (strcasecmp(k.c_str(), name.c_str()) == 0) return v;
    return {};
  }
};

/// The demo dataset, simulated once for the whole suite (the paper's seven objects).
struct demo_fixture {
  temp_dir dir;
  sim::demo_dataset demo;
  std::string background;
  demo_fixture() {
    auto d = sim::prepare_demo(dir.path, "paper");
    if (!d) throw std::runtime_error(d.error().text());
    demo = std::move(*d);
    background = read_file(demo.background_path);
  }
  const sim::capture_entry& object(const std::string& name) const {
    for (const auto& c : demo.summary.captures)
      if (c.name == name) return c;
    throw std::runtime_error("no object " + name);
  }
  std::string capture(const std::string& name) const { return read_file(dir.path / object(name).capture); }
  std::string geometry(const std::string& name) const { return read_file(dir.path / object(name).geometry); }
};

inline demo_fixture& demo() {
  static demo_fixture f;
  return f;
}

class Daemon : public ::testing::Test {
 protected:
  void SetUp() override { start(); }
  void TearDown() override {
    if (srv) srv->stop();
  }

  void start(std::function<void(daemon::daemon_settings&)> tweak = {}) {
    daemon::daemon_settings s;
    s.host = "127.0.0.1";
    s.port = 0;
    s.data_dir = data.path;
    s.kb = data.path / "kb.sqlite";
    s.workers = 2;
    s.shutdown_timeout_s = 5;
    s.web_dir = fs::path(LLMATERIAL_SOURCE_DIR) / "web";
    if (tweak) tweak(s);
    auto fin = daemon::finalize(s);
    ASSERT_TRUE(fin.empty()) << fin.front();
    auto r = daemon::server::start(s);
    ASSERT_TRUE(r) << r.error().text();
    srv = std::move(*r);
    base = "http://127.0.0.1:" + std::to_string(srv->port());
  }

  reply call(const std::string& method, const std::string& path, const std::string& body = {},
             const std::string& content_type = "application/json",
             std::vector<std::pair<std::string, std::string>> headers = {}) {
    llm::http_request req;
    req.method = method;
    req.url = base + path;
    req.body = body;
    headers.emplace_back("Content-Type", content_type);
    req.headers = headers;
    req.timeouts.total_s = 120;
    auto r = llm::http_fetch(req);
    reply out;
    if (!r) {
      ADD_FAILURE() << method << " " << path << ": " << r.error().message;
      return out;
    }
    out.status = r->status;
    out.raw = r->body;
    out.headers = r->headers;
    out.body = json::parse(r->body, nullptr, false);
    return out;
  }

  reply post_form(const std::string& path, const form& f, std::vector<std::pair<std::string, std::string>> headers = {}) {
    return call("POST", path, f.done(), f.content_type(), std::move(headers));
  }

  form identify_form(const std::string& object, bool with_geometry = true) {
    form f;
    f.file("capture", object + ".bin", demo().capture(object)).file("background", "background.bin", demo().background);
    if (with_geometry) f.field("geometry", demo().geometry(object));
    return f;
  }

  /// Sends raw bytes on a fresh connection and returns what came back before the server closed
  /// (or `wait` passed).
  std::string raw_exchange(const std::string& bytes, std::chrono::milliseconds wait = std::chrono::milliseconds(3000)) {
    net::io_context io;
    net::ip::tcp::socket sock(io);
    sock.connect({net::ip::make_address("127.0.0.1"), srv->port()});
    net::write(sock, net::buffer(bytes));
    std::string got;
    const auto deadline = std::chrono::steady_clock::now() + wait;
    sock.non_blocking(true);
    while (std::chrono::steady_clock::now() < deadline) {
      char buf[4096];
      boost::system::error_code ec;
      const std::size_t n = sock.read_some(net::buffer(buf), ec);
      if (n) got.append(buf, n);
      if (ec == net::error::would_block) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
        continue;
      }
      if (ec) break;
    }
    return got;
  }

  temp_dir data;
  std::unique_ptr<daemon::server> srv;
  std::string base;
};

struct ws_reader {
  net::io_context io;
  beast::websocket::stream<net::ip::tcp::socket> ws{io};
  explicit ws_reader(unsigned short port, const std::string& subscribe) {
    ws.next_layer().connect({net::ip::make_address("127.0.0.1"), port});
    timeval tv{15, 0};
    setsockopt(ws.next_layer().native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    ws.handshake("127.0.0.1", "/ws");
    ws.write(net::buffer(subscribe));
  }
  /// Messages until one of `type` arrives (that one included), at most 2000.
  std::vector<json> until(const std::string& type) {
    std::vector<json> got;
    for (int i = 0; i < 2000; ++i) {
      beast::flat_buffer buf;
      boost::system::error_code ec;
      ws.read(buf, ec);
      if (ec) break;
      got.push_back(json::parse(beast::buffers_to_string(buf.data())));
      if (got.back()["type"] == type) break;
    }
    return got;
  }
};

}  // namespace llmaterial_test
