#include "fake_http_server.hpp"

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>

#include <cctype>
#include <cstdio>
#include <ctime>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>

namespace llmaterial::test {

namespace net = boost::asio;
namespace http = boost::beast::http;
using tcp = net::ip::tcp;

namespace {

const char* reason_of(int status) {
  switch (status) {
    case 200: return "OK";
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 404: return "Not Found";
    case 422: return "Unprocessable Entity";
    case 429: return "Too Many Requests";
    case 500: return "Internal Server Error";
    case 502: return "Bad Gateway";
    case 503: return "Service Unavailable";
    default: return "Status";
  }
}

std::string head(int status, const std::string& content_type,
                 const std::vector<std::pair<std::string, std::string>>& extra, const std::string& framing) {
  std::string h = "HTTP/1.1 " + std::to_string(status) + " " + reason_of(status) + "\r\n";
  if (!content_type.empty()) h += "Content-Type: " + content_type + "\r\n";
  h += "Date: " + http_date() + "\r\n";
  for (const auto& [k, v] : extra) h += k + ": " + v + "\r\n";
  h += framing;
  h += "Connection: close\r\n\r\n";
  return h;
}

// One socket per connection: Asio for accept/read, the native descriptor for writes and for the
// shutdown that wakes blocked threads at stop.
bool write_all(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n <= 0) return false;
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
  return true;
}

}  // namespace

std::string recorded_request::header(const std::string& lower_name) const {
  const auto it = headers.find(lower_name);
  return it == headers.end() ? std::string() : it->second;
}

bool recorded_request::targets(const std::string& path) const {
  return target == path || target.rfind(path + "?", 0) == 0;
}

std::string http_date() {
  char b[64];
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::strftime(b, sizeof b, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  return b;
}

bool response_writer::write_raw(std::string_view bytes) {
  if (gone_) return false;
  if (!write_all(fd_, bytes)) gone_ = true;
  return !gone_;
}

bool response_writer::send(int status, const std::string& content_type, const std::string& body,
                           const std::vector<std::pair<std::string, std::string>>& extra) {
  return write_raw(head(status, content_type, extra, "Content-Length: " + std::to_string(body.size()) + "\r\n") + body);
}

bool response_writer::begin_chunked(int status, const std::string& content_type,
                                    const std::vector<std::pair<std::string, std::string>>& extra) {
  return write_raw(head(status, content_type, extra, "Transfer-Encoding: chunked\r\n"));
}

bool response_writer::chunk(std::string_view data) {
  if (data.empty()) return !gone_;
  char size[32];
  std::snprintf(size, sizeof size, "%zx\r\n", data.size());
  return write_raw(std::string(size) + std::string(data) + "\r\n");
}

bool response_writer::end_chunked() { return write_raw("0\r\n\r\n"); }

bool response_writer::pause(std::chrono::milliseconds d) {
  std::unique_lock lock(server_.mu_);
  return !server_.cv_.wait_for(lock, d, [&] { return server_.stopping(); });
}

void response_writer::close() {
  ::shutdown(fd_, SHUT_RDWR);
  gone_ = true;
}

fake_http_server::fake_http_server(handler h) : handler_(std::move(h)) {
  net::io_context ioc;
  tcp::acceptor acc(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  port_ = acc.local_endpoint().port();
  listen_fd_ = acc.release();  // the accept thread owns it from here on
  acceptor_ = std::thread([this] { accept_loop(); });
}

fake_http_server::~fake_http_server() { stop(); }

std::string fake_http_server::base_url() const { return "http://127.0.0.1:" + std::to_string(port_); }

std::vector<recorded_request> fake_http_server::requests() const {
  std::lock_guard lock(mu_);
  return requests_;
}

std::vector<recorded_request> fake_http_server::requests_to(const std::string& path) const {
  std::lock_guard lock(mu_);
  std::vector<recorded_request> out;
  for (const auto& r : requests_)
    if (r.targets(path)) out.push_back(r);
  return out;
}

void fake_http_server::stop() {
  if (stopping_.exchange(true)) return;
  {
    std::lock_guard lock(mu_);
    cv_.notify_all();
    for (int fd : open_fds_) ::shutdown(fd, SHUT_RDWR);
  }
  ::shutdown(listen_fd_, SHUT_RDWR);  // makes the blocking accept return
  if (acceptor_.joinable()) acceptor_.join();
  std::vector<std::thread> workers;
  {
    std::lock_guard lock(mu_);
    workers.swap(workers_);
  }
  for (auto& t : workers) t.join();
  ::close(listen_fd_);
}

void fake_http_server::accept_loop() {
  net::io_context ioc;
  tcp::acceptor acc(ioc);
  boost::system::error_code ec;
  acc.assign(tcp::v4(), listen_fd_, ec);
  while (!stopping_) {
    tcp::socket s(ioc);
    acc.accept(s, ec);
    if (ec || stopping_) break;
    const int fd = s.release(ec);
    if (ec) continue;
    std::lock_guard lock(mu_);
    open_fds_.push_back(fd);
    workers_.emplace_back([this, fd] { serve(fd); });
  }
  acc.release(ec);  // stop() closes the descriptor
}

void fake_http_server::serve(int fd) {
  net::io_context ioc;
  tcp::socket s(ioc);
  boost::system::error_code ec;
  s.assign(tcp::v4(), fd, ec);
  boost::beast::flat_buffer buf;
  http::request_parser<http::string_body> parser;
  parser.body_limit(64u << 20);
  http::read(s, buf, parser, ec);
  if (!ec && !stopping_) {
    const auto& msg = parser.get();
    recorded_request r;
    r.method = std::string(msg.method_string());
    r.target = std::string(msg.target());
    for (const auto& f : msg) {
      std::string k(f.name_string());
      for (char& c : k) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      r.headers[k] = std::string(f.value());
    }
    r.body = msg.body();
    r.json = nlohmann::json::parse(r.body, nullptr, false);
    if (r.json.is_discarded()) r.json = nullptr;
    {
      std::lock_guard lock(mu_);
      requests_.push_back(r);
    }
    response_writer w(*this, fd);
    try {
      handler_(r, w);
    } catch (const std::exception& e) {
      w.send(500, "text/plain", std::string("fake server handler threw: ") + e.what());
    }
  }
  ::shutdown(fd, SHUT_RDWR);
  {
    std::lock_guard lock(mu_);
    open_fds_.erase(std::remove(open_fds_.begin(), open_fds_.end(), fd), open_fds_.end());
  }
  s.close(ec);  // closes fd
}

unsigned short closed_port() {
  net::io_context ioc;
  tcp::acceptor acc(ioc, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0));
  const unsigned short p = acc.local_endpoint().port();
  acc.close();
  return p;
}

}  // namespace llmaterial::test
