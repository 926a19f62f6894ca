#pragma once
// Private to llmaterial_daemon: what the transport (server.cpp: Beast sessions) and the API
// (api.cpp: routes) share. The API never sees a socket; the transport never sees a pipeline type.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/thread_pool.hpp>
#include <nlohmann/json.hpp>

#include "llmaterial/daemon/history_store.hpp"
#include "llmaterial/daemon/metrics.hpp"
#include "llmaterial/daemon/outbound_queue.hpp"
#include "llmaterial/daemon/settings.hpp"
#include "llmaterial/pipeline/error.hpp"
#include "llmaterial/pipeline/identify.hpp"

namespace llmaterial::daemon::detail {

/// One HTTP request as the API sees it (the body already read within the limits).
struct http_in {
  std::string method;                          ///< "GET", "POST", ...
  std::string path;                            ///< percent-decoded, without the query
  std::map<std::string, std::string> query;    ///< decoded query parameters (last one wins)
  std::string content_type;
  std::string body;
  /// When the request's headers were read: the time until the body is whole is the upload's.
  std::chrono::steady_clock::time_point headers_at = std::chrono::steady_clock::now();
};

struct http_reply {
  unsigned status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

/// Called once, from any thread, with the response.
using reply_fn = std::function<void(http_reply)>;

/// The one mapping from an error kind to an HTTP status.
unsigned http_status(pipeline::error_kind kind) noexcept;
/// {"error": {"type": ..., "message": ...}} with http_status(kind).
http_reply error_reply(const pipeline::error& e);
http_reply json_reply(unsigned status, const nlohmann::json& body);

/// A connected WebSocket client, as the hub sees it. send() and close() are thread-safe.
class ws_client {
 public:
  virtual ~ws_client() = default;
  /// Queues {"type": type, "seq": n, ...msg} unless the client filtered `topic` out.
  virtual void send(const std::string& type, const nlohmann::json& msg, msg_priority p) = 0;
  /// Sends a close frame (going away); the session ends when the peer answers.
  virtual void close() = 0;
  /// Closes the socket at once (a peer that did not answer the close frame).
  virtual void abort() = 0;
};

/// Every connected client; broadcast fans a message out without waiting for anyone.
class ws_hub {
 public:
  void join(const std::shared_ptr<ws_client>& c);
  void broadcast(const std::string& type, const nlohmann::json& msg, msg_priority p);
  void close_all();
  void abort_all();
  /// Sessions still alive (closing ones included).
  std::size_t clients();

 private:
  std::vector<std::shared_ptr<ws_client>> live();
  std::mutex mu_;
  std::vector<std::weak_ptr<ws_client>> clients_;
};

/// Runs `fn` on `ex` and waits for its result (for worker threads, never io threads).
template <class Executor, class Fn>
auto run_on(Executor ex, Fn fn) -> decltype(fn()) {
  // Shared, so a task dropped unrun (a stopped pool) breaks the promise instead of hanging get().
  auto task = std::make_shared<std::packaged_task<decltype(fn())()>>(std::move(fn));
  auto fut = task->get_future();
  boost::asio::post(ex, [task] { (*task)(); });
  return fut.get();
}

/// An asynchronous identification or analysis: what GET /jobs/{id} returns.
struct job {
  std::string id;
  std::string kind;   ///< "analyze" | "identify"
  std::string state = "queued";  ///< queued | running | done | failed
  std::string stage;  ///< decode, dsp, retrieval, reasoning, storing
  nlohmann::json result;
  nlohmann::json error;
};

/// The daemon's shared state (owned by server::impl).
struct daemon_state {
  daemon_settings settings;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  boost::asio::thread_pool workers;
  boost::asio::thread_pool db_thread{1};  ///< the one serial executor that owns SQLite
  boost::asio::thread_pool probe_thread{1};  ///< /healthz's LLM probe: never behind DSP jobs, never on SQLite
  std::optional<pipeline::knowledge_base> kb;   ///< touched only on db_thread
  std::optional<history_store> history;         ///< touched only on db_thread
  pipeline::reasoner reason;
  metrics_registry metrics;
  ws_hub hub;
  std::atomic<int> jobs_in_flight{0};
  std::atomic<bool> stopping{false};
  std::mutex jobs_mu;
  std::map<std::string, job> jobs;        ///< the last max_kept_jobs
  std::deque<std::string> job_order;
  std::atomic<std::uint64_t> next_job{1};
  std::string job_prefix;  ///< random per daemon run, so a job id never repeats across restarts
  static constexpr std::size_t max_kept_jobs = 1000;
  std::string web_dir;

  explicit daemon_state(daemon_settings s)
      : settings(std::move(s)), workers(static_cast<std::size_t>(std::max(1, settings.workers))) {}
  template <class Fn>
  auto on_db(Fn fn) { return run_on(db_thread.get_executor(), std::move(fn)); }
};

/// The routes (api.cpp). handle() runs on an io thread and never blocks: work goes to the pools.
class api {
 public:
  explicit api(daemon_state& s);
  void handle(http_in in, reply_fn reply);
  /// Whether the request carries the token (always true without one); constant-time.
  bool authorized(const std::string& authorization, const std::string& cookie) const;

 private:
  daemon_state& s_;
};

}  // namespace llmaterial::daemon::detail
