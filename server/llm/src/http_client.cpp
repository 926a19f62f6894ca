#include "llmaterial/llm/http_client.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <limits>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>

namespace llmaterial::llm {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using steady = std::chrono::steady_clock;

std::string http_url::origin() const {
  const bool v6 = host.find(':') != std::string::npos;
  return "http://" + (v6 ? "[" + host + "]" : host) + ":" + port;
}

std::string http_url::base() const { return origin() + prefix; }

tl::expected<http_url, std::string> parse_http_url(std::string_view url) {
  const std::string u(url);
  const auto scheme_end = u.find("://");
  if (scheme_end == std::string::npos)
    return tl::unexpected("malformed URL '" + u + "': expected http://host[:port][/path]");
  std::string scheme = u.substr(0, scheme_end);
  std::transform(scheme.begin(), scheme.end(), scheme.begin(), [](unsigned char c) { return std::tolower(c); });
  if (scheme != "http")
    return tl::unexpected("unsupported URL scheme '" + scheme + "' in " + u +
                          ": only http:// is supported (put a TLS-terminating proxy in front for https)");
  std::string rest = u.substr(scheme_end + 3);
  const auto slash = rest.find('/');
  std::string authority = rest.substr(0, slash);
  std::string path = slash == std::string::npos ? "" : rest.substr(slash);
  if (const auto q = path.find_first_of("?#"); q != std::string::npos) path.erase(q);
  while (!path.empty() && path.back() == '/') path.pop_back();
  if (authority.find('@') != std::string::npos)
    return tl::unexpected("malformed URL '" + u + "': credentials in the URL are not supported (use api_key)");

  http_url out;
  out.prefix = path;
  if (!authority.empty() && authority.front() == '[') {
    const auto close = authority.find(']');
    if (close == std::string::npos) return tl::unexpected("malformed URL '" + u + "': unterminated '[' in host");
    out.host = authority.substr(1, close - 1);
    const std::string tail = authority.substr(close + 1);
    if (!tail.empty()) {
      if (tail.front() != ':') return tl::unexpected("malformed URL '" + u + "': junk after ']'");
      out.port = tail.substr(1);
    }
  } else {
    const auto colon = authority.rfind(':');
    out.host = authority.substr(0, colon);
    if (colon != std::string::npos) out.port = authority.substr(colon + 1);
  }
  if (out.host.empty()) return tl::unexpected("malformed URL '" + u + "': no host");
  if (out.port.empty()) out.port = "80";
  if (!std::all_of(out.port.begin(), out.port.end(), [](unsigned char c) { return std::isdigit(c); }) ||
      out.port.size() > 5 || std::stoi(out.port) > 65535 || std::stoi(out.port) == 0)
    return tl::unexpected("malformed URL '" + u + "': bad port '" + out.port + "'");
  return out;
}

namespace {

std::string seconds(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%g s", s);
  return b;
}

std::string lower_first(std::string s) {
  if (!s.empty()) s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

steady::duration to_duration(double s) {
  if (!(s > 0)) s = 0.001;
  return std::chrono::duration_cast<steady::duration>(std::chrono::duration<double>(std::min(s, 1e7)));
}

// Runs one async operation on the call's private io_context to completion. Beast's tcp_stream
// timeouts only exist for async operations, which is why a synchronous client is written this way.
template <class Initiate>
beast::error_code run_op(net::io_context& ioc, Initiate&& initiate, std::size_t* bytes = nullptr) {
  beast::error_code result = net::error::would_block;
  std::size_t n = 0;
  initiate([&](beast::error_code ec, std::size_t transferred = 0) {
    result = ec;
    n = transferred;
  });
  ioc.restart();
  ioc.run();
  if (bytes) *bytes = n;
  return result;
}

class exchange {
 public:
  exchange(const http_request& req, http_url url, std::string target)
      : req_(req), url_(std::move(url)), target_(std::move(target)), stream_(ioc_),
        start_(steady::now()), total_deadline_(start_ + to_duration(req.timeouts.total_s)) {}

  tl::expected<http_response, http_error> run(const http_body_sink& sink) {
    if (auto r = connect(); !r) return tl::unexpected(r.error());
    if (auto r = send(); !r) return tl::unexpected(r.error());
    return receive(sink);
  }

 private:
  enum class phase { connect, first_byte, idle };

  std::string where() const { return url_.origin() + target_; }

  // Arms the stream timer with the phase's limit or the total deadline, whichever is sooner, and
  // remembers which one it was so a timeout can be reported as the right kind.
  void arm(phase p) {
    const double s = p == phase::connect ? req_.timeouts.connect_s
                     : p == phase::first_byte ? req_.timeouts.first_byte_s
                                              : req_.timeouts.idle_s;
    const auto phase_deadline = steady::now() + to_duration(s);
    total_bound_ = total_deadline_ <= phase_deadline;
    stream_.expires_at(std::min(phase_deadline, total_deadline_));
    phase_ = p;
  }

  http_error timeout_error() const {
    if (total_bound_)
      return {http_error::kind::total_timeout,
              where() + " did not finish within " + seconds(req_.timeouts.total_s) + " (total timeout)"};
    switch (phase_) {
      case phase::connect:
        return {http_error::kind::connect_timeout,
                "cannot connect to " + url_.origin() + " within " + seconds(req_.timeouts.connect_s) +
                    " (connect timeout)"};
      case phase::first_byte:
        return {http_error::kind::first_byte_timeout,
                "no response within " + seconds(req_.timeouts.first_byte_s) + " from " + where()};
      case phase::idle:
        break;
    }
    return {http_error::kind::idle_timeout,
            "no data for " + seconds(req_.timeouts.idle_s) + " from " + where() + " (idle timeout)"};
  }

  tl::expected<void, http_error> connect() {
    tcp::resolver resolver(ioc_);
    tcp::resolver::results_type endpoints;
    // The resolver has no timer of its own; a steady timer cancels it at the connect deadline.
    net::steady_timer timer(ioc_);
    const auto deadline = std::min(steady::now() + to_duration(req_.timeouts.connect_s), total_deadline_);
    timer.expires_at(deadline);
    bool timed_out = false;
    timer.async_wait([&](beast::error_code ec) {
      if (!ec) {
        timed_out = true;
        resolver.cancel();
      }
    });
    beast::error_code rec = net::error::would_block;
    resolver.async_resolve(url_.host, url_.port, [&](beast::error_code ec, tcp::resolver::results_type r) {
      rec = ec;
      endpoints = std::move(r);
      timer.cancel();
    });
    ioc_.restart();
    ioc_.run();
    if (timed_out) {
      return tl::unexpected(http_error{http_error::kind::connect_timeout,
                                       "cannot resolve " + url_.host + " for " + url_.origin() + " within " +
                                           seconds(req_.timeouts.connect_s) + " (connect timeout)"});
    }
    if (rec) {
      return tl::unexpected(http_error{http_error::kind::resolve, "cannot resolve host '" + url_.host + "' of " +
                                                                      url_.origin() + ": " + lower_first(rec.message())});
    }
    arm(phase::connect);
    const auto ec = run_op(ioc_, [&](auto&& h) {
      stream_.async_connect(endpoints, [h](beast::error_code e, const tcp::endpoint&) mutable { h(e, 0); });
    });
    if (ec == beast::error::timeout) return tl::unexpected(timeout_error());
    if (ec)
      return tl::unexpected(
          http_error{http_error::kind::connect, "cannot connect to " + url_.origin() + ": " + lower_first(ec.message())});
    return {};
  }

  tl::expected<void, http_error> send() {
    http::request<http::string_body> r;
    const std::string method = req_.method.empty() ? "GET" : req_.method;
    r.method(http::string_to_verb(method));
    if (r.method() == http::verb::unknown) r.method_string(method);
    r.target(target_);
    r.version(11);
    const bool v6 = url_.host.find(':') != std::string::npos;
    r.set(http::field::host, (v6 ? "[" + url_.host + "]" : url_.host) + (url_.port == "80" ? "" : ":" + url_.port));
    r.set(http::field::user_agent, "llmaterial/" BOOST_BEAST_VERSION_STRING);
    r.set(http::field::accept, "*/*");
    r.set(http::field::connection, "close");
    if (!req_.body.empty() || r.method() == http::verb::post || r.method() == http::verb::put)
      r.set(http::field::content_type, "application/json");
    for (const auto& [k, v] : req_.headers) r.set(k, v);
    r.body() = req_.body;
    r.prepare_payload();

    arm(phase::first_byte);
    const auto ec = run_op(ioc_, [&](auto&& h) { http::async_write(stream_, r, h); });
    if (ec == beast::error::timeout) return tl::unexpected(timeout_error());
    if (ec)
      return tl::unexpected(
          http_error{http_error::kind::io, "cannot send the request to " + where() + ": " + lower_first(ec.message())});
    return {};
  }

  tl::expected<http_response, http_error> receive(const http_body_sink& sink) {
    http::response_parser<http::buffer_body> parser;
    // Streams may run long; the non-streamed copy is capped below. Not boost::none: Beast 1.74
    // compares a Content-Length against an empty optional as "over the limit".
    parser.body_limit(std::numeric_limits<std::uint64_t>::max());
    parser.header_limit(64 * 1024);

    arm(phase::first_byte);
    auto ec = run_op(ioc_, [&](auto&& h) { http::async_read_header(stream_, buffer_, parser, h); });
    if (ec == beast::error::timeout) return tl::unexpected(timeout_error());
    if (ec == http::error::end_of_stream || ec == net::error::eof || ec == net::error::connection_reset)
      return tl::unexpected(http_error{http_error::kind::io, where() + " closed the connection without answering (" +
                                                                 lower_first(ec.message()) + ")"});
    if (ec)
      return tl::unexpected(http_error{http_error::kind::protocol,
                                       "bad HTTP response from " + where() + ": " + lower_first(ec.message())});

    http_response out;
    const auto& head = parser.get();
    out.status = static_cast<int>(head.result_int());
    out.reason = std::string(head.reason());
    for (const auto& f : head) out.headers.emplace_back(std::string(f.name_string()), std::string(f.value()));
    out.content_type = std::string(head[http::field::content_type]);
    const bool to_sink = sink && out.status >= 200 && out.status < 300;

    std::array<char, 16 * 1024> buf{};
    bool got_body_byte = false;
    while (!parser.is_done()) {
      parser.get().body().data = buf.data();
      parser.get().body().size = buf.size();
      arm(got_body_byte ? phase::idle : phase::first_byte);
      ec = run_op(ioc_, [&](auto&& h) { http::async_read_some(stream_, buffer_, parser, h); });
      if (ec == http::error::need_buffer) ec = {};
      const std::size_t n = buf.size() - parser.get().body().size;
      if (n > 0) {
        got_body_byte = true;
        const std::string_view piece(buf.data(), n);
        if (to_sink) {
          if (!sink(piece)) {
            return tl::unexpected(http_error{http_error::kind::aborted, "stopped reading " + where()});
          }
        } else if (out.body.size() < req_.body_limit) {
          out.body.append(piece.substr(0, req_.body_limit - out.body.size()));
        }
      }
      if (ec == beast::error::timeout) return tl::unexpected(timeout_error());
      if (ec) {
        // The head arrived, so the status is known; report what was read and why it stopped.
        out.complete = false;
        out.incomplete_reason = (ec == http::error::partial_message || ec == net::error::eof ||
                                         ec == http::error::end_of_stream)
                                    ? "connection closed mid-body"
                                    : lower_first(ec.message());
        break;
      }
    }
    beast::error_code ignored;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
    return out;
  }

  const http_request& req_;
  http_url url_;
  std::string target_;
  net::io_context ioc_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  steady::time_point start_, total_deadline_;
  phase phase_ = phase::connect;
  bool total_bound_ = false;
};

}  // namespace

tl::expected<http_response, http_error> http_fetch(const http_request& req, const http_body_sink& sink) {
  auto url = parse_http_url(req.url);
  if (!url) return tl::unexpected(http_error{http_error::kind::bad_url, url.error()});
  // The request target is the URL's path (prefix here) with its query, if any.
  std::string target;
  {
    const auto scheme_end = req.url.find("://");
    const auto slash = req.url.find('/', scheme_end + 3);
    target = slash == std::string::npos ? "/" : req.url.substr(slash);
    if (const auto hash = target.find('#'); hash != std::string::npos) target.erase(hash);
    if (target.empty()) target = "/";
  }
  try {
    exchange x(req, *url, target);
    return x.run(sink);
  } catch (const std::exception& e) {
    // Asio/Beast throw only on resource exhaustion here; turn it into a value at the module edge.
    return tl::unexpected(http_error{http_error::kind::io, "HTTP request to " + req.url + " failed: " + e.what()});
  }
}

}  // namespace llmaterial::llm
