#pragma once
// Private to llmaterial_daemon: what the transport (server.cpp: Beast sessions) and the API
// (api.cpp: routes) share. The API never sees a socket; the transport never sees a pipeline type.
#include <algorithm>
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
#include <string_view>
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
#include "llmaterial/pipeline/analyze.hpp"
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

/// What GET /kb/documents answers without waiting for the database thread (which may be busy
/// ingesting): the stored documents as of the last write, and the uploads not stored (yet) —
/// queued, in one of the ingest stages, or failed (the last 20 failures, with their error).
/// Thread-safe. The stored list is refreshed on the database thread after every write.
class kb_catalog {
 public:
  struct upload {
    std::uint64_t key = 0;
    std::string name;
    std::string status = "queued";  ///< queued | parsing | chunking | embedding | indexing | failed
    std::size_t done = 0, total = 0;
    nlohmann::json error;           ///< {type, message} when failed
  };
  void set_stored(std::vector<nlohmann::json> docs) {
    std::lock_guard lk(mu_);
    stored_ = std::move(docs);
  }
  std::uint64_t queued(const std::string& name) {
    std::lock_guard lk(mu_);
    // A new upload of a name replaces that name's earlier failure.
    std::erase_if(uploads_, [&](const upload& u) { return u.name == name && u.status == "failed"; });
    upload u;
    u.key = ++next_;
    u.name = name;
    uploads_.push_back(std::move(u));
    return next_;
  }
  void stage(std::uint64_t key, std::string_view status, std::size_t done, std::size_t total) {
    std::lock_guard lk(mu_);
    for (auto& u : uploads_)
      if (u.key == key) u.status = status, u.done = done, u.total = total;
  }
  /// Stored (it is in the stored list from now on) or unchanged: the entry goes.
  void finished(std::uint64_t key) {
    std::lock_guard lk(mu_);
    std::erase_if(uploads_, [&](const upload& u) { return u.key == key; });
  }
  void failed(std::uint64_t key, nlohmann::json error) {
    std::lock_guard lk(mu_);
    for (auto& u : uploads_)
      if (u.key == key) u.status = "failed", u.error = std::move(error);
    std::size_t failures = 0;
    for (auto it = uploads_.rbegin(); it != uploads_.rend(); ++it) failures += it->status == "failed";
    while (failures > 20) {  // bounded: the oldest failures go first
      auto it = std::find_if(uploads_.begin(), uploads_.end(), [](const upload& u) { return u.status == "failed"; });
      uploads_.erase(it);
      --failures;
    }
  }
  /// Stored documents (id order), then the uploads not stored, oldest first.
  nlohmann::json list() const {
    std::lock_guard lk(mu_);
    nlohmann::json out = nlohmann::json::array();
    for (const auto& d : stored_) out.push_back(d);
    for (const auto& u : uploads_) {
      nlohmann::json e = {{"id", nullptr}, {"name", u.name}, {"status", u.status}};
      if (u.total > 0) e["done"] = u.done, e["total"] = u.total;
      if (u.status == "failed") e["error"] = u.error;
      out.push_back(std::move(e));
    }
    return out;
  }
  std::optional<nlohmann::json> stored(long long id) const {
    std::lock_guard lk(mu_);
    for (const auto& d : stored_)
      if (d.value("id", -1LL) == id) return d;
    return std::nullopt;
  }

 private:
  mutable std::mutex mu_;
  std::vector<nlohmann::json> stored_;
  std::deque<upload> uploads_;
  std::uint64_t next_ = 0;
};

class source_registry;  // sources.cpp: the live sources (/sources)

/// The daemon's shared state (owned by server::impl).
struct daemon_state {
  daemon_settings settings;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  boost::asio::thread_pool workers;
  boost::asio::thread_pool db_thread{1};  ///< the one serial executor that owns SQLite
  boost::asio::thread_pool probe_thread{1};  ///< /healthz's LLM probe: never behind DSP jobs, never on SQLite
  std::optional<pipeline::knowledge_base> kb;   ///< touched only on db_thread
  std::optional<history_store> history;         ///< touched only on db_thread
  kb_catalog catalog;                           ///< GET /kb/documents, without the database thread
  pipeline::reasoner reason;
  metrics_registry metrics;
  ws_hub hub;
  std::shared_ptr<source_registry> sources;  ///< made by start_sources(); stopped by stop_sources()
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

/// The live sources (sources.cpp, docs/api.md "Live sources"): made when the server starts,
/// stopped (every source stopped and joined) first thing on shutdown.
void start_sources(daemon_state& s);
void stop_sources(daemon_state& s);
/// Routes /sources and /sources/...; runs on an io thread and never blocks.
void handle_sources(daemon_state& s, http_in& in, const reply_fn& reply);

/// Re-reads the stored documents into s.catalog. On the database thread only.
void refresh_catalog(daemon_state& s);

/// Everything an /analyze or /identify request asked for, parsed and validated on the io thread.
struct measurement_request {
  pipeline::capture_data capture;
  std::string cfg_text;
  std::string cfg_name;
  std::optional<pipeline::capture_data> background;
  std::optional<pipeline::capture_data> reference;  ///< metal object of the same shape (reference mode)
  std::optional<dsp::geometry_hint> geometry;
  std::string model;                        ///< options.model: another model of the daemon's LLM backend
  std::optional<long long> calibration_id;  ///< explicit; otherwise the active one
  pipeline::measure_options measure;
  bool rag = true;
  int top_k = 6;
  nlohmann::json input_hashes = nlohmann::json::object();
  bool async = false;
};

/// Runs one analyze/identify job on the calling worker thread (it holds one jobs_in_flight slot,
/// given back when it ends): the job's messages on /ws (job, parameters, maps, result, each with
/// `tags` merged in, e.g. {"source": id, "frames": [a, b]}), the history record, and `reply` with
/// the 200 body (or the error) unless `async` (then the caller has answered 202 already).
void run_measurement_job(daemon_state& s, measurement_request request, bool identify, bool async, reply_fn reply,
                         double receive_ms, double parse_ms, const nlohmann::json& tags);

/// The `options` object of /analyze and /identify (layout, iq, target hint, search window, doa)
/// applied to `measure`; also a live source's options. Errors name the option.
pipeline::result<void> measure_options_from_json(const nlohmann::json& options, pipeline::measure_options& measure);

/// sha256 hex of bytes (the input hashes of a job).
std::string hash_of(std::string_view bytes);
/// The history store's error as the glue's.
pipeline::error from_store(const store_error& e);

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
