#pragma once
/// A small synchronous HTTP/1.1 client on Boost.Beast for talking to LLM and embedding servers:
/// plain TCP (http:// only), one request per connection, separate connect / first-byte / idle /
/// total timeouts, and a streaming body callback (chunked transfer, Content-Length or
/// close-delimited bodies alike). Each call owns its io_context, so calls from different threads
/// never share state. https:// is refused as unsupported (put a TLS-terminating proxy in front).
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <tl/expected.hpp>

namespace llmaterial::llm {

/// http://host[:port][/prefix] split into its parts. IPv6 literals in brackets ("[::1]").
struct http_url {
  std::string host;
  std::string port;    ///< "80" when absent
  std::string prefix;  ///< path prefix without trailing '/', "" for none
  /// "http://host:port" (for messages about the connection).
  std::string origin() const;
  /// origin() + prefix.
  std::string base() const;
};

/// Errors: "unsupported URL scheme 'https' in https://...: only http:// is supported ...",
/// "malformed URL '...': ...".
tl::expected<http_url, std::string> parse_http_url(std::string_view url);

struct http_timeouts {
  double connect_s = 5;       ///< DNS + TCP connect
  double first_byte_s = 60;   ///< request sent → first byte of the response body
  double idle_s = 60;         ///< between two received pieces of the body
  double total_s = 600;       ///< the whole exchange
};

struct http_request {
  std::string method = "GET";
  std::string url;  ///< full URL: base + path, e.g. "http://127.0.0.1:11434/api/chat"
  std::vector<std::pair<std::string, std::string>> headers;
  std::string body;  ///< sent with Content-Type application/json unless a header overrides it
  http_timeouts timeouts;
  std::size_t body_limit = 64u << 20;  ///< bytes kept in http_response::body (non-streamed)
};

struct http_response {
  int status = 0;
  std::string reason;
  std::string content_type;
  std::vector<std::pair<std::string, std::string>> headers;
  std::string body;  ///< the whole body, unless it went to the sink (2xx with a sink)
  bool complete = true;  ///< false when the body ended early (peer closed mid-chunk, reset)
  std::string incomplete_reason;  ///< why, when !complete ("connection closed mid-body: ...")
};

struct http_error {
  enum class kind {
    bad_url,             ///< malformed or unsupported URL
    resolve,             ///< host name did not resolve
    connect,             ///< connection refused / unreachable
    connect_timeout,
    first_byte_timeout,  ///< nothing received within first_byte_s
    idle_timeout,        ///< no data for idle_s mid-body
    total_timeout,
    io,                  ///< read/write failure, connection reset
    protocol,            ///< not HTTP, bad chunk framing, body over limit
    aborted              ///< the sink asked to stop
  } what = kind::io;
  std::string message;  ///< "cannot connect to http://127.0.0.1:11434: Connection refused"
};

/// Receives body pieces of a 2xx response as they arrive; return false to stop reading (the call
/// then fails with kind::aborted; the caller knows why it stopped).
using http_body_sink = std::function<bool(std::string_view piece)>;

/// Sends `req` and reads the response. With a sink, 2xx bodies are streamed to it; other statuses
/// are collected into http_response::body (so error bodies can be read). A body that ends early
/// (peer closed mid-chunk) sets complete = false rather than failing, so callers can report what
/// they got. The first-byte timeout runs until the first body byte (headers alone do not stop
/// it), then the idle timeout applies between pieces. Never throws.
tl::expected<http_response, http_error> http_fetch(const http_request& req, const http_body_sink& sink = {});

}  // namespace llmaterial::llm
