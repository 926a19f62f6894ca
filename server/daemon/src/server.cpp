// The daemon's transport: listener, HTTP sessions and WebSocket sessions on Boost.Beast 1.74.
// Each connection lives on its own strand; a session has at most one outstanding write; every read
// has a deadline and a size limit, so a slow or hostile client costs one socket and a bounded
// buffer, never a thread.
#include "llmaterial/daemon/server.hpp"

#include <array>
#include <malloc.h>
#include <sys/resource.h>

#include <csignal>
#include <cstdio>
#include <random>
#include <set>
#include <thread>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <spdlog/spdlog.h>

#include "daemon_internal.hpp"
#include "llmaterial/llm/llm.hpp"
#include "llmaterial/pipeline/contract_json.hpp"

namespace llmaterial::daemon {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
using nlohmann::json;
using namespace detail;

// ---------------------------------------------------------------------------------------------
// hub

namespace detail {

void ws_hub::join(const std::shared_ptr<ws_client>& c) {
  std::lock_guard lk(mu_);
  std::erase_if(clients_, [](const auto& w) { return w.expired(); });
  clients_.push_back(c);
}

std::vector<std::shared_ptr<ws_client>> ws_hub::live() {
  std::vector<std::shared_ptr<ws_client>> out;
  std::lock_guard lk(mu_);
  for (const auto& w : clients_)
    if (auto c = w.lock()) out.push_back(std::move(c));
  return out;
}

void ws_hub::broadcast(const std::string& type, const json& msg, msg_priority p) {
  for (const auto& c : live()) c->send(type, msg, p);  // each send only posts to that client's strand
}

void ws_hub::close_all() {
  // The entries stay until each session ends (clients() then counts the ones still closing).
  for (const auto& c : live()) c->close();
}

void ws_hub::abort_all() {
  for (const auto& c : live()) c->abort();
}

std::size_t ws_hub::clients() {
  std::lock_guard lk(mu_);
  std::erase_if(clients_, [](const auto& w) { return w.expired(); });
  return clients_.size();
}

}  // namespace detail

namespace {

std::string percent_decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hex(s[i + 1]) >= 0 && hex(s[i + 2]) >= 0) {
      out.push_back(static_cast<char>(hex(s[i + 1]) * 16 + hex(s[i + 2])));
      i += 2;
    } else if (plus_is_space && s[i] == '+') {
      out.push_back(' ');
    } else {
      out.push_back(s[i]);
    }
  }
  return out;
}

void split_target(std::string_view target, std::string& path, std::map<std::string, std::string>& query) {
  const auto q = target.find('?');
  path = percent_decode(target.substr(0, q), false);
  if (q == std::string_view::npos) return;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    std::string_view kv = rest.substr(0, amp);
    const auto eq = kv.find('=');
    if (!kv.empty()) {
      query[percent_decode(kv.substr(0, eq), true)] =
          eq == std::string_view::npos ? std::string() : percent_decode(kv.substr(eq + 1), true);
    }
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
}

// Which route a path counts under in the metrics: the route pattern, never the raw path, so a
// client requesting random paths cannot grow the label set.
std::string route_label(const std::string& method, const std::string& path) {
  static const std::vector<std::pair<std::string, std::string>> prefixes = {
      {"/kb/documents/", "/kb/documents/{id}"}, {"/identifications/", "/identifications/{id}"},
      {"/jobs/", "/jobs/{id}"}, {"/calibrations/", "/calibrations/{id}"}};
  static const std::vector<std::string> exact = {"/", "/healthz", "/metrics", "/openapi.json", "/analyze", "/identify",
                                                 "/kb/documents", "/kb/search", "/kb/reindex", "/identifications",
                                                 "/calibrations", "/calibrations/active", "/ws", "/login"};
  for (const auto& e : exact)
    if (path == e) return e;
  for (const auto& [p, label] : prefixes)
    if (path.rfind(p, 0) == 0) return label;
  return method == "GET" || method == "HEAD" ? "static" : "other";
}

/// `s` with control characters as \xNN and at most 300 bytes: safe to write into a log line.
std::string printable(std::string_view s) {
  std::string out;
  for (unsigned char c : s.substr(0, 300)) {
    if (c < 0x20 || c == 0x7f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  if (s.size() > 300) out += "…";
  return out;
}

// Without the token: the page and its files (they hold no data), the API description, the login,
// and a health check that says only status and version.
bool is_public(const std::string& method, const std::string& path) {
  const std::string route = route_label(method, path);
  const bool is_get = method == "GET" || method == "HEAD";
  return (is_get && (route == "static" || route == "/" || route == "/healthz" || route == "/openapi.json")) ||
         (method == "POST" && path == "/login");
}

// ---------------------------------------------------------------------------------------------
// WebSocket session

class ws_session : public ws_client, public std::enable_shared_from_this<ws_session> {
 public:
  ws_session(tcp::socket&& socket, daemon_state& s, std::atomic<int>& connections)
      : ws_(std::move(socket)), s_(s), connections_(connections) {
    connections_.fetch_add(1);  // a WebSocket counts against max_connections like any connection
  }
  ~ws_session() override { connections_.fetch_sub(1); }

  void run(http::request<http::string_body> req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));  // pings, idle close
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "llmaterial/" LLMATERIAL_VERSION); }));
    ws_.read_message_max(64 * 1024);
    ws_.async_accept(req, beast::bind_front_handler(&ws_session::on_accept, shared_from_this()));
  }

  void send(const std::string& type, const json& msg, msg_priority p) override {
    json m = msg;
    m["type"] = type;
    net::post(ws_.get_executor(), [self = shared_from_this(), m = std::move(m), type, p]() mutable {
      if (self->closed_ || !self->wants(type)) return;
      m["seq"] = ++self->seq_;
      self->queue_.push(m.dump(-1, ' ', false, json::error_handler_t::replace), p);
      if (self->queue_.overflowed()) {  // hopelessly behind: let it go rather than hold its backlog
        spdlog::warn("websocket client too slow ({} messages queued): closing it", self->queue_.size());
        self->close_now();
        return;
      }
      self->write_next();
    });
  }

  void close() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] { self->close_now(); });
  }

  void abort() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      beast::get_lowest_layer(self->ws_).socket().close(ec);  // pending operations end with an error
    });
  }

 private:
  // Replies to the client's own messages always arrive, whatever it subscribed to.
  bool wants(const std::string& type) const {
    return topics_.empty() || topics_.count(type) || type == "pong" || type == "subscribed" || type == "error";
  }

  void on_accept(beast::error_code ec) {
    if (ec) return;
    s_.hub.join(shared_from_this());
    s_.metrics.gauge("llmaterial_ws_clients", "Connected WebSocket clients").with({}).inc();
    counted_ = true;
    read_next();
  }

  void read_next() {
    ws_.async_read(in_, beast::bind_front_handler(&ws_session::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) {
      finish();
      return;
    }
    const std::string text = beast::buffers_to_string(in_.data());
    in_.consume(in_.size());
    const json j = json::parse(text, nullptr, false);
    // Only a string "type" counts: json::value() would throw on {"type": 1}, and nothing may throw here.
    const std::string type = j.is_object() && j.contains("type") && j["type"].is_string() ? j["type"].get<std::string>() : "";
    if (type == "subscribe" && j.contains("topics") && j["topics"].is_array()) {
      topics_.clear();
      for (const auto& t : j["topics"])
        if (t.is_string() && topics_.size() < 64) topics_.insert(t.get<std::string>());
      send("subscribed", {{"topics", topics_}}, msg_priority::must_deliver);
    } else if (type == "ping") {
      send("pong", json::object(), msg_priority::normal);
    } else {
      send("error", {{"error", {{"type", "invalid_argument"},
                                {"message", "expected {\"type\": \"subscribe\", \"topics\": [...]} or {\"type\": \"ping\"}"}}}},
           msg_priority::normal);
    }
    read_next();
  }

  void write_next() {
    if (writing_ || queue_.empty() || closed_) return;
    writing_ = true;
    current_ = queue_.take();
    ws_.text(true);
    ws_.async_write(net::buffer(current_), beast::bind_front_handler(&ws_session::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    if (ec) {
      finish();
      return;
    }
    write_next();
  }

  void close_now() {
    if (closed_) return;
    closed_ = true;
    ws_.async_close(websocket::close_code::going_away, [self = shared_from_this()](beast::error_code) { self->finish(); });
  }

  void finish() {
    closed_ = true;
    if (counted_) {
      counted_ = false;
      s_.metrics.gauge("llmaterial_ws_clients", "Connected WebSocket clients").with({}).dec();
    }
  }

  websocket::stream<beast::tcp_stream> ws_;
  daemon_state& s_;
  std::atomic<int>& connections_;
  beast::flat_buffer in_;
  outbound_queue queue_;
  std::string current_;
  std::set<std::string> topics_;
  std::uint64_t seq_ = 0;
  bool writing_ = false, closed_ = false, counted_ = false;
};

// ---------------------------------------------------------------------------------------------
// HTTP session

class http_session : public std::enable_shared_from_this<http_session> {
 public:
  http_session(tcp::socket&& socket, daemon_state& s, api& a, std::atomic<int>& connections)
      : stream_(std::move(socket)), s_(s), api_(a), connections_(connections) {}
  ~http_session() { connections_.fetch_sub(1); }

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&http_session::read_next, shared_from_this()));
  }

 private:
  static std::chrono::milliseconds ms_of(double s) { return std::chrono::milliseconds(static_cast<long long>(1000 * s)); }

  void read_next() {
    parser_.emplace();
    parser_->body_limit(s_.settings.body_limit_bytes);
    parser_->header_limit(static_cast<std::uint32_t>(s_.settings.header_limit_bytes));
    // Headers must arrive within request_timeout_s (idle_timeout_s between keep-alive requests),
    // the body within request_timeout_s: a slowloris client holds one socket that long, then is cut off.
    stream_.expires_after(ms_of(served_ ? std::min(s_.settings.idle_timeout_s, s_.settings.request_timeout_s) : s_.settings.request_timeout_s));
    http::async_read_header(stream_, buffer_, *parser_, beast::bind_front_handler(&http_session::on_header, shared_from_this()));
  }

  void on_header(beast::error_code ec, std::size_t n) {
    started_ = std::chrono::steady_clock::now();  // a request's latency counts from its headers
    if (ec) return on_read(ec, n);
    stream_.expires_after(ms_of(s_.settings.request_timeout_s));
    const auto& h = parser_->get();
    {
      // The token is checked before the body is read: without it nobody makes the daemon buffer an upload.
      std::string path;
      std::map<std::string, std::string> q;
      split_target(std::string(h.target()), path, q);
      const std::string method(h.method_string());
      const bool upgrade = websocket::is_upgrade(h);
      const bool authorized = api_.authorized(std::string(h[http::field::authorization]), std::string(h[http::field::cookie])) ||
                              (upgrade && q.count("token") && api_.authorized("Bearer " + q["token"], ""));
      // Routes open to anyone take no body worth buffering (a login is a few bytes).
      if (!authorized || upgrade) {
        const std::size_t small = method == "POST" ? 4096 : 0;
        parser_->body_limit(small);  // chunked bodies
        if (const auto len = parser_->content_length(); len && *len > small) {
          keep_alive_ = false;
          drain_ = true;
          return write(error_reply({pipeline::error_kind::too_large, "this request takes no body of that size", path}), method, path);
        }
      }
      if (upgrade && !authorized) {
        keep_alive_ = false;
        http_reply r = error_reply({pipeline::error_kind::unauthorized, "a valid token is required (Authorization: Bearer TOKEN, the login cookie, or ?token=)", "/ws"});
        r.headers.emplace_back("WWW-Authenticate", "Bearer");
        return write(std::move(r), method, path);
      }
      // A page on another site must not open our WebSocket in the user's browser (browsers send Origin).
      if (upgrade && !h[http::field::origin].empty()) {
        std::string origin(h[http::field::origin]);
        const auto scheme = origin.find("://");
        if (scheme != std::string::npos) origin = origin.substr(scheme + 3);
        if (!beast::iequals(origin, h[http::field::host])) {
          keep_alive_ = false;
          return write(error_reply({pipeline::error_kind::unauthorized, "WebSocket from another origin (" + origin + ") refused", "/ws"}),
                       method, path);
        }
      }
      if (!upgrade && !is_public(method, path) && !authorized) {
        keep_alive_ = false;
        drain_ = true;
        http_reply r = error_reply({pipeline::error_kind::unauthorized, "a valid token is required (Authorization: Bearer TOKEN, or the login cookie)", path});
        r.headers.emplace_back("WWW-Authenticate", "Bearer");
        return write(std::move(r), method, path);
      }
    }
    if (const auto len = parser_->content_length(); len && *len > s_.settings.body_limit_bytes) {
      // Refused before a byte of the body is read (and before any 100 Continue).
      keep_alive_ = false;
      drain_ = true;
      return write(error_reply({pipeline::error_kind::too_large,
                                "the request body (" + std::to_string(*len) + " bytes) is larger than the limit of " +
                                    std::to_string(s_.settings.body_limit_bytes) + " bytes (body_limit_bytes)",
                                ""}),
                   std::string(h.method_string()), std::string(h.target()).substr(0, std::string(h.target()).find('?')));
    }
    // Beast reads min(64 KiB, free capacity) per call: with the few KiB a header leaves free, a
    // 6 MB upload took ~1500 reads and 150 ms. Room for 64 KiB reads makes it ~100 reads.
    if (buffer_.capacity() < 128 * 1024) buffer_.reserve(128 * 1024);
    if (beast::iequals(h[http::field::expect], "100-continue")) {
      // curl and browsers wait for this before sending a large body.
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, 11);
      http::async_write(stream_, *cont, [self = shared_from_this(), cont](beast::error_code wec, std::size_t) {
        if (wec) return self->shutdown();
        http::async_read(self->stream_, self->buffer_, *self->parser_,
                         beast::bind_front_handler(&http_session::on_read, self));
      });
      return;
    }
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&http_session::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout || ec == net::error::eof ||
        ec == net::error::connection_reset || ec == net::error::operation_aborted) {
      return shutdown();
    }
    if (ec) {
      // Malformed HTTP or over a limit: answer in words, then close (the stream position is lost).
      const bool too_big = ec == http::error::body_limit;
      const bool header_big = ec == http::error::header_limit;
      pipeline::error e{too_big || header_big ? pipeline::error_kind::too_large : pipeline::error_kind::invalid_argument,
                        too_big ? "the request body is larger than the limit of " + std::to_string(s_.settings.body_limit_bytes) +
                                      " bytes (body_limit_bytes)"
                        : header_big ? "the request headers are larger than " + std::to_string(s_.settings.header_limit_bytes) + " bytes"
                                     : "malformed HTTP request: " + ec.message(),
                        ""};
      http_reply r = error_reply(e);
      if (header_big) r.status = 431;
      keep_alive_ = false;
      drain_ = too_big;  // the client may still be sending: read it away so it sees the answer
      return write(std::move(r), "-", "-");
    }
    auto req = parser_->release();
    stream_.expires_never();  // the handler may take a while (an LLM); the write gets its own deadline
    if (websocket::is_upgrade(req)) {
      std::string path;
      std::map<std::string, std::string> q;
      split_target(std::string(req.target()), path, q);
      if (path != "/ws") {
        keep_alive_ = false;
        return write(error_reply({pipeline::error_kind::not_found, "WebSocket is served at /ws", path}), "GET", path);
      }
      // The token (header, cookie or ?token=) and the Origin were checked with the headers (on_header).
      spdlog::info("GET /ws 101");
      std::make_shared<ws_session>(stream_.release_socket(), s_, connections_)->run(std::move(req));
      return;
    }
    keep_alive_ = req.keep_alive();
    http_in in;
    in.method = std::string(req.method_string());
    split_target(std::string(req.target()), in.path, in.query);
    in.content_type = std::string(req[http::field::content_type]);
    const bool authorized = api_.authorized(std::string(req[http::field::authorization]), std::string(req[http::field::cookie]));
    in.body = std::move(req.body());
    in.headers_at = started_;
    const std::string method = in.method, path = in.path;
    if (!authorized) in.query["_public"] = "1";  // healthz without the token says only status and version
    auto self = shared_from_this();
    try {
      api_.handle(std::move(in), [self, method, path](http_reply r) {
        net::post(self->stream_.get_executor(), [self, r = std::move(r), method, path]() mutable {
          self->write(std::move(r), method, path);
        });
      });
    } catch (const std::exception& e) {  // nothing may escape into the io_context: it would end the daemon
      write(error_reply({pipeline::error_kind::internal, e.what(), path}), method, path);
    }
  }

  void write(http_reply r, const std::string& method, const std::string& path) {
    auto res = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(r.status), 11);
    res->set(http::field::server, "llmaterial/" LLMATERIAL_VERSION);
    res->set(http::field::content_type, r.content_type);
    for (const auto& [k, v] : r.headers) res->set(k, v);
    res->keep_alive(keep_alive_ && !s_.stopping.load());
    res->body() = std::move(r.body);
    res->prepare_payload();
    if (method == "HEAD") {  // the headers of the GET, Content-Length included, without the body
      const auto n = res->body().size();
      res->body().clear();
      res->content_length(n);
    }
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started_).count();
    // A client chooses the method and the path: control characters are escaped in the log (no
    // forged lines) and the metrics see only known methods and route patterns (bounded labels).
    spdlog::info("{} {} {} {} {:.1f}ms", printable(method), printable(path), r.status, res->body().size(), ms);
    const std::string route = route_label(method, path);
    static const std::set<std::string> known_methods = {"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"};
    s_.metrics.counter("llmaterial_http_requests_total", "HTTP requests by route and status", {"method", "route", "status"})
        .with({known_methods.count(method) ? method : std::string("other"), route, std::to_string(r.status)})
        .inc();
    s_.metrics.histogram("llmaterial_http_request_duration_ms", "HTTP request latency", default_latency_buckets_ms(), {"route"})
        .with({route})
        .observe(ms);
    stream_.expires_after(std::chrono::seconds(60));
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (!ec && self->drain_) return self->linger();
      if (ec || !res->keep_alive()) return self->shutdown();
      self->served_ = true;
      self->read_next();
    });
  }

  void shutdown() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  // After refusing a body mid-upload: stop sending, read and discard what the client still sends
  // (at most 64 MiB, at most 5 s), so its write does not fail before it reads our answer.
  void linger() {
    shutdown();
    stream_.expires_after(std::chrono::seconds(5));
    scratch_.resize(64 * 1024);
    drain_next();
  }

  void drain_next() {
    stream_.async_read_some(net::buffer(scratch_), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
      self->drained_ += n;
      if (ec || self->drained_ > (std::size_t{64} << 20)) return;
      self->drain_next();
    });
  }

  beast::tcp_stream stream_;
  daemon_state& s_;
  api& api_;
  std::atomic<int>& connections_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  bool keep_alive_ = true;
  bool served_ = false;
  bool drain_ = false;  ///< read away the rest of a refused upload before closing
  std::size_t drained_ = 0;
  std::vector<char> scratch_;  ///< a request was answered on this connection (the next wait is idle_timeout_s)
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// server

struct server::impl {
  explicit impl(daemon_settings s) : state(std::move(s)), routes(state) {}
  daemon_state state;
  api routes;
  std::atomic<int> connections{0};  // before ioc: sessions destroyed with ioc still count down on it
  net::io_context ioc;
  std::optional<tcp::acceptor> acceptor;
  std::vector<std::thread> io_threads;
  unsigned short port = 0;
  std::once_flag stopped;

  // A refused connection, its 503 written: closing it at once with the client's request still
  // unread would send a reset, which can destroy the reply before the client reads it. So it is
  // half-closed and drained (discarding) until the client closes or a second passes; at most 64
  // at a time (past that, closed at once: a flood gets resets).
  std::atomic<int> refusing{0};
  void refuse(tcp::socket socket) {
    beast::error_code ignored;
    socket.shutdown(tcp::socket::shutdown_send, ignored);
    if (refusing.fetch_add(1) >= 64) {
      refusing.fetch_sub(1);
      socket.close(ignored);
      return;
    }
    struct closing {
      // The timer runs on the socket's strand: its close never races the drain's read.
      closing(tcp::socket s, std::atomic<int>& n) : sock(std::move(s)), timer(sock.get_executor()), count(n) {}
      ~closing() { count.fetch_sub(1); }
      tcp::socket sock;
      net::steady_timer timer;
      std::atomic<int>& count;
      std::array<char, 2048> buf{};
    };
    auto c = std::make_shared<closing>(std::move(socket), refusing);
    c->timer.expires_after(std::chrono::seconds(1));
    c->timer.async_wait([c](beast::error_code) {
      beast::error_code e;
      c->sock.close(e);
    });
    struct drain {
      std::shared_ptr<closing> c;
      void operator()(beast::error_code ec, std::size_t) {
        if (ec) {
          c->timer.cancel();
          return;
        }
        c->sock.async_read_some(net::buffer(c->buf), drain{c});
      }
    };
    c->sock.non_blocking(false, ignored);
    c->sock.async_read_some(net::buffer(c->buf), drain{c});
  }

  void accept() {
    acceptor->async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
      if (ec == net::error::operation_aborted || !acceptor->is_open()) return;
      if (ec) {  // EMFILE and friends: say so and retry shortly rather than spin
        spdlog::warn("accept failed: {}; retrying in 100 ms", ec.message());
        auto t = std::make_shared<net::steady_timer>(ioc, std::chrono::milliseconds(100));
        t->async_wait([this, t](beast::error_code) { accept(); });
        return;
      }
      {
        if (connections.fetch_add(1) >= state.settings.max_connections) {
          connections.fetch_sub(1);
          spdlog::warn("refusing a connection: {} open (max_connections)", state.settings.max_connections);
          static const std::string busy =
              "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: 5\r\nConnection: close\r\n"
              "Content-Length: 87\r\n\r\n{\"error\": {\"type\": \"unavailable\", \"message\": \"too many connections (max_connections)\"}}";
          beast::error_code ignored;
          socket.non_blocking(true, ignored);
          socket.write_some(net::buffer(busy), ignored);  // best effort: a short reply, never a wait
          refuse(std::move(socket));
        } else {
          std::make_shared<http_session>(std::move(socket), state, routes, connections)->run();
        }
      }
      accept();
    });
  }
};

server::server(std::unique_ptr<impl> p) : impl_(std::move(p)) {}

server::~server() { stop(); }

unsigned short server::port() const noexcept { return impl_->port; }

void tune_allocator_for_reuse() noexcept {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);   // the largest glibc allows on 64-bit (HEAP_MAX_SIZE / 2)
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

pipeline::result<std::unique_ptr<server>> server::start(daemon_settings settings) {
  using pipeline::error_kind;
  tune_allocator_for_reuse();
  std::error_code fec;
  std::filesystem::create_directories(settings.data_dir, fec);
  if (fec) return pipeline::fail(error_kind::io, "cannot create the data directory: " + fec.message(), settings.data_dir.string());
  // Each connection is a file descriptor: let the daemon use what the hard limit allows.
  rlimit nofile{};
  if (getrlimit(RLIMIT_NOFILE, &nofile) == 0 && nofile.rlim_cur < nofile.rlim_max) {
    nofile.rlim_cur = nofile.rlim_max;
    setrlimit(RLIMIT_NOFILE, &nofile);
  }
  auto p = std::make_unique<impl>(std::move(settings));
  auto& st = p->state;
  {
    std::random_device rd;
    char prefix[24];
    std::snprintf(prefix, sizeof prefix, "%06x%06x-", static_cast<unsigned>(rd() & 0xffffff), static_cast<unsigned>(rd() & 0xffffff));
    st.job_prefix = prefix;
  }
  st.web_dir = st.settings.web_dir.empty() ? std::string(LLMATERIAL_WEB_DIR) : st.settings.web_dir.string();

  // Stores, on the database thread that will own them.
  auto opened = st.on_db([&st]() -> pipeline::result<void> {
    auto h = history_store::open((st.settings.data_dir / "daemon.sqlite").string());
    if (!h) return pipeline::fail(error_kind::storage, h.error().message);
    st.history = std::move(*h);
    auto kb = pipeline::open_knowledge_base(st.settings.kb, rag::make_builtin_embedder());
    if (!kb) return tl::unexpected(kb.error());
    st.kb = std::move(*kb);
    refresh_catalog(st);
    return {};
  });
  if (!opened) return tl::unexpected(opened.error());
  st.reason = llm::make_reasoner(st.settings.llm_backend == "builtin" ? std::nullopt
                                                                       : std::optional<llm::llm_settings>(st.settings.llm));

  beast::error_code ec;
  const auto address = net::ip::make_address(st.settings.host == "localhost" ? "127.0.0.1" : st.settings.host, ec);
  if (ec) return pipeline::fail(error_kind::invalid_argument, "not an IP address: " + ec.message(), "host " + st.settings.host);
  const tcp::endpoint ep{address, static_cast<unsigned short>(st.settings.port)};
  p->acceptor.emplace(p->ioc);
  p->acceptor->open(ep.protocol(), ec);
  if (!ec) p->acceptor->set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) p->acceptor->bind(ep, ec);
  if (!ec) p->acceptor->listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    return pipeline::fail(error_kind::io, "cannot listen: " + ec.message(),
                          st.settings.host + ":" + std::to_string(st.settings.port));
  p->port = p->acceptor->local_endpoint().port();
  start_sources(st);
  p->accept();
  for (int i = 0; i < std::max(1, st.settings.io_threads); ++i) p->io_threads.emplace_back([io = &p->ioc] { io->run(); });
  return std::unique_ptr<server>(new server(std::move(p)));
}

void server::stop() {
  if (!impl_) return;
  std::call_once(impl_->stopped, [this] {
    auto& st = impl_->state;
    st.stopping = true;
    stop_sources(st);  // every live source stopped (RECORD_STOP sent) and joined first
    net::post(impl_->ioc, [this] {
      beast::error_code ec;
      impl_->acceptor->close(ec);
    });
    // Running jobs may finish (their replies still go out) up to the timeout.
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<long long>(1000 * st.settings.shutdown_timeout_s));
    while (st.jobs_in_flight.load() > 0 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    st.hub.close_all();
    // Let the close handshakes finish (each session goes when its peer answered), 2 s at most.
    const auto close_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (st.hub.clients() > 0 && std::chrono::steady_clock::now() < close_deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    st.hub.abort_all();  // whoever did not answer the close frame in time
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the last replies on their way out
    impl_->ioc.stop();
    for (auto& t : impl_->io_threads)
      if (t.joinable()) t.join();
    st.workers.join();
    st.probe_thread.join();
    st.on_db([&st] {
      st.kb.reset();
      st.history.reset();
      return 0;
    });
    st.db_thread.join();
    spdlog::info("stopped");
  });
}

pipeline::result<long long> server::import_calibration(const dsp::calibration& cal, const std::string& name, bool make_active) {
  auto& st = impl_->state;
  return st.on_db([&]() -> pipeline::result<long long> {
    auto list = st.history->list_calibrations();
    if (!list) return pipeline::fail(pipeline::error_kind::storage, list.error().message);
    std::optional<long long> id;
    for (const auto& c : *list)
      if (c.name == name && c.fingerprint == cal.fingerprint && c.k_m2 == cal.k_m2) id = c.id;
    if (!id) {
      calibration_record rec;
      rec.name = name;
      rec.k_m2 = cal.k_m2;
      rec.fingerprint = cal.fingerprint;
      rec.calibration = pipeline::calibration_to_json(cal);
      auto added = st.history->add_calibration(rec);
      if (!added) return pipeline::fail(pipeline::error_kind::storage, added.error().message);
      id = *added;
    }
    if (make_active) {
      auto r = st.history->set_active_calibration(*id);
      if (!r) return pipeline::fail(pipeline::error_kind::storage, r.error().message);
    }
    return *id;
  });
}

void server::run_until_signal() {
  net::io_context sig_ioc;
  net::signal_set signals(sig_ioc, SIGINT, SIGTERM);
  signals.async_wait([](beast::error_code, int sig) { spdlog::info("signal {}: shutting down (again to stop at once)", sig); });
  sig_ioc.run();
  signals.clear();  // the default action again: a second Ctrl-C ends the process now
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  stop();
}

}  // namespace llmaterial::daemon
