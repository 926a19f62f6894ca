#pragma once
/// A real HTTP/1.1 server on 127.0.0.1:<ephemeral> for tests: a background accept thread, one
/// thread per connection, one request per connection. The handler writes the response with raw
/// control over the bytes (Content-Length or chunked framing, pauses, abrupt closes), so fakes can
/// reproduce a peer's wire format byte for byte. Every request is recorded. Stopping (destructor)
/// shuts every socket down, which wakes handlers blocked in a pause or a write; never hangs.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

namespace llmaterial::test {

struct recorded_request {
  std::string method;
  std::string target;                         ///< "/api/chat" (with query, if any)
  std::map<std::string, std::string> headers; ///< names lower-cased
  std::string body;
  nlohmann::json json;                        ///< body parsed as JSON; null when it is not JSON
  std::string header(const std::string& lower_name) const;
  /// Whether the request is for `path` (ignoring a query string).
  bool targets(const std::string& path) const;
};

class fake_http_server;

/// Writes one response on the connection. Methods return false once the client has gone.
class response_writer {
 public:
  /// A whole response with Content-Length. `extra` headers are written as given.
  bool send(int status, const std::string& content_type, const std::string& body,
            const std::vector<std::pair<std::string, std::string>>& extra = {});
  /// Status line and headers of a chunked response.
  bool begin_chunked(int status, const std::string& content_type,
                     const std::vector<std::pair<std::string, std::string>>& extra = {});
  /// One chunk (hex size, CRLF, data, CRLF). Empty data is skipped (it would end the body).
  bool chunk(std::string_view data);
  /// The terminating zero-length chunk.
  bool end_chunked();
  /// Exact bytes, no framing.
  bool write_raw(std::string_view bytes);
  /// Pauses; returns false when the server is stopping (the handler should return).
  bool pause(std::chrono::milliseconds d);
  /// Closes the connection now (a truncated response when called mid-body).
  void close();
  bool client_gone() const noexcept { return gone_; }

 private:
  friend class fake_http_server;
  response_writer(fake_http_server& server, int fd) : server_(server), fd_(fd) {}
  fake_http_server& server_;
  int fd_;
  bool gone_ = false;
};

class fake_http_server {
 public:
  using handler = std::function<void(const recorded_request&, response_writer&)>;
  explicit fake_http_server(handler h);
  ~fake_http_server();
  fake_http_server(const fake_http_server&) = delete;
  fake_http_server& operator=(const fake_http_server&) = delete;

  unsigned short port() const noexcept { return port_; }
  /// "http://127.0.0.1:<port>"
  std::string base_url() const;
  std::vector<recorded_request> requests() const;
  /// The recorded requests to one path, e.g. "/api/chat".
  std::vector<recorded_request> requests_to(const std::string& path) const;
  void stop();

 private:
  friend class response_writer;
  void accept_loop();
  void serve(int fd);
  bool stopping() const noexcept { return stopping_; }

  handler handler_;
  int listen_fd_ = -1;
  unsigned short port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread acceptor_;
  mutable std::mutex mu_;
  std::condition_variable cv_;  // wakes pauses on stop
  std::vector<std::thread> workers_;
  std::vector<int> open_fds_;
  std::vector<recorded_request> requests_;
};

/// A port on 127.0.0.1 where nothing listens (bound, then closed): connecting is refused.
unsigned short closed_port();

/// "Thu, 01 Jan 2025 00:00:00 GMT"-style date for headers.
std::string http_date();

}  // namespace llmaterial::test
