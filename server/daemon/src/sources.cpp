// Live sources (docs/api.md §14 "Live sources"): POST /sources starts a DCA1000 or a replay,
// whose frames go through the same analysis as an upload — on the worker pool, at most one
// analysis per source at a time (a frame that arrives meanwhile is counted as skipped, never
// queued without bound) — to /ws as `parameters` and `maps` tagged with the source and frame;
// `source_status` once a second and on every state change.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <deque>
#include <thread>

#include <arpa/inet.h>
#include <spdlog/spdlog.h>

#include "daemon_internal.hpp"
#include "llmaterial/ingest/live_source.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/frame_analyzer.hpp"

namespace llmaterial::daemon::detail {

using nlohmann::json;
using pipeline::error;
using pipeline::error_kind;
using clock_type = std::chrono::steady_clock;

namespace {

constexpr std::size_t max_sources = 8;         // running at once
constexpr std::size_t max_kept_sources = 32;   // with the stopped ones
constexpr int max_frames_per_request = 64;     // average, identify_frames, background/calibration frames
constexpr std::size_t max_pending = 8;         // blocks waiting for the worker, per source

struct frame_copy {
  std::uint64_t number = 0;
  std::uint64_t lost_bytes = 0;
  clock_type::time_point complete_at;
  std::vector<std::byte> bytes;
};

/// A request waiting for the next N frames (record a background or a calibration).
struct frame_wait {
  std::size_t need = 0;
  std::vector<frame_copy> got;
  clock_type::time_point deadline;
  std::function<void(pipeline::result<std::vector<frame_copy>>)> done;  // runs on a worker
};

double percentile(std::deque<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

void push_bounded(std::deque<double>& d, double v, std::size_t cap = 256) {
  d.push_back(v);
  while (d.size() > cap) d.pop_front();
}

}  // namespace

/// One live source and what the daemon does with its frames.
struct source_entry {
  std::string id, type;
  json spec;  // the request as given, without the cfg text
  dsp::radar_config cfg;
  std::string cfg_text, cfg_name;
  pipeline::measure_options measure;
  std::optional<dsp::geometry_hint> geometry;
  std::optional<dsp::calibration> calibration;
  std::optional<long long> calibration_id;
  std::string calibration_name;
  std::optional<pipeline::capture_data> background;  // given as a path, or recorded live
  std::size_t average = 1;
  std::size_t identify_every = 0;  // frames; 0 = never on its own
  std::size_t identify_frames = 8;
  bool include_lossy = false;
  std::unique_ptr<ingest::live_source> src;
  /// Made on the worker when first needed and again after the background or calibration
  /// changed; only the worker holding `busy` touches it (one analysis per source at a time).
  std::optional<pipeline::frame_analyzer> analyzer;

  std::mutex mu;  // everything below
  bool analyzer_stale = true;
  std::deque<frame_copy> recent;    // the last keep() frames
  std::vector<frame_copy> block;    // frames gathered for the next (averaged) analysis
  std::deque<std::vector<frame_copy>> pending;  // blocks waiting while the worker is busy (bounded)
  std::vector<frame_copy> spare;    // buffers to reuse
  bool busy = false;                // an analysis is on a worker
  bool identify_busy = false;
  std::size_t since_identify = 0;
  std::uint64_t analyzed = 0, skipped = 0, excluded = 0, failed = 0, identify_skipped = 0;
  std::string last_error;           // the last analysis failure (no target, ...)
  std::deque<double> dsp_ms, latency_ms;
  clock_type::time_point last_maps{};
  std::vector<std::shared_ptr<frame_wait>> waits;
  std::atomic<bool> final_status_sent{false};
  bool status_when_idle = false;  // the source ended while frames were still being analysed
  std::atomic<bool> ready{false};  // src is set: callbacks may look at it

  std::size_t keep() const { return std::max<std::size_t>({average, identify_frames, 1}); }
};

class source_registry {
 public:
  explicit source_registry(daemon_state& s) : s_(s), ticker_([this] { tick_loop(); }) {}
  ~source_registry() { stop_all(); }

  void stop_all() {
    {
      std::lock_guard lk(mu_);
      if (stopped_) return;
      stopped_ = true;
    }
    cv_.notify_all();
    if (ticker_.joinable()) ticker_.join();
    std::vector<std::shared_ptr<source_entry>> all;
    {
      std::lock_guard lk(mu_);
      for (auto& [id, e] : entries_) all.push_back(e);
    }
    for (auto& e : all) e->src->stop();
    for (auto& e : all) e->src->join();
  }

  void handle(http_in& in, const reply_fn& reply);

 private:
  void tick_loop();
  void broadcast_status(source_entry& e);
  json status_json(source_entry& e);
  void on_frame(const std::shared_ptr<source_entry>& e, const ingest::source_frame& f);
  void analyze_block(const std::shared_ptr<source_entry>& e, std::vector<frame_copy> frames);
  void start_identify(const std::shared_ptr<source_entry>& e, std::vector<frame_copy> frames, const reply_fn* reply);
  pipeline::result<std::shared_ptr<source_entry>> create(const json& body);
  std::shared_ptr<source_entry> find(const std::string& id) {
    std::lock_guard lk(mu_);
    auto it = entries_.find(id);
    return it == entries_.end() ? nullptr : it->second;
  }
  void wait_frames(const std::shared_ptr<source_entry>& e, std::size_t n, std::function<void(pipeline::result<std::vector<frame_copy>>)> done);

  daemon_state& s_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stopped_ = false;
  std::map<std::string, std::shared_ptr<source_entry>> entries_;
  std::deque<std::string> order_;
  std::uint64_t next_id_ = 1;
  std::thread ticker_;
};

namespace {

pipeline::capture_data capture_of(const std::vector<frame_copy>& frames, const std::string& name) {
  pipeline::capture_data c;
  std::size_t n = 0;
  for (const auto& f : frames) n += f.bytes.size();
  c.bytes.reserve(n);
  for (const auto& f : frames) c.bytes.insert(c.bytes.end(), f.bytes.begin(), f.bytes.end());
  c.name = name;
  return c;
}

pipeline::result<std::uint16_t> port_of(const json& body, const char* key, std::uint16_t fallback) {
  if (!body.contains(key)) return fallback;
  const auto& v = body[key];
  if (!v.is_number_integer() || v.get<long long>() < 1 || v.get<long long>() > 65535)
    return pipeline::fail(error_kind::invalid_argument, std::string(key) + " must be an integer 1..65535", std::string("field '") + key + "'");
  return static_cast<std::uint16_t>(v.get<long long>());
}

pipeline::result<std::string> ip_of(const json& body, const char* key, const std::string& fallback) {
  if (!body.contains(key)) return fallback;
  in_addr a{};
  if (!body[key].is_string() || inet_pton(AF_INET, body[key].get<std::string>().c_str(), &a) != 1)
    return pipeline::fail(error_kind::invalid_argument, std::string(key) + " must be an IPv4 address such as 192.168.33.180",
                          std::string("field '") + key + "'");
  return body[key].get<std::string>();
}

pipeline::result<std::size_t> count_of(const json& body, const char* key, std::size_t fallback, long long lo, long long hi) {
  if (!body.contains(key)) return fallback;
  const auto& v = body[key];
  if (!v.is_number_integer() || v.get<long long>() < lo || v.get<long long>() > hi)
    return pipeline::fail(error_kind::invalid_argument,
                          std::string(key) + " must be an integer " + std::to_string(lo) + ".." + std::to_string(hi),
                          std::string("field '") + key + "'");
  return static_cast<std::size_t>(v.get<long long>());
}

pipeline::result<double> number_of(const json& body, const char* key, double fallback, double lo, double hi) {
  if (!body.contains(key)) return fallback;
  const auto& v = body[key];
  if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < lo || v.get<double>() > hi) {
    std::ostringstream os;
    os << key << " must be a number in [" << lo << ", " << hi << "]";
    return pipeline::fail(error_kind::invalid_argument, os.str(), std::string("field '") + key + "'");
  }
  return v.get<double>();
}

pipeline::result<bool> flag_of(const json& body, const char* key, bool fallback) {
  if (!body.contains(key)) return fallback;
  if (!body[key].is_boolean()) return pipeline::fail(error_kind::invalid_argument, std::string(key) + " must be true or false", std::string("field '") + key + "'");
  return body[key].get<bool>();
}

}  // namespace

pipeline::result<std::shared_ptr<source_entry>> source_registry::create(const json& body) {
  if (!body.is_object()) return pipeline::fail(error_kind::invalid_argument, "send a JSON object, e.g. {\"type\": \"replay\", \"capture\": \"…\", \"cfg\": \"…\"}");
  static const std::vector<std::string> known = {"type", "cfg", "cfg_name", "dca_ip", "host_ip", "config_port", "data_port", "serial_port",
                                                 "packet_delay_us", "stop_grace_ms", "capture", "speed", "loop", "average",
                                                 "identify_every", "identify_frames", "include_lossy", "calibration", "geometry",
                                                 "background", "options"};
  for (auto it = body.begin(); it != body.end(); ++it)
    if (std::find(known.begin(), known.end(), it.key()) == known.end())
      return pipeline::fail(error_kind::invalid_argument, "unknown field '" + it.key().substr(0, 40) + "'", "body");
  const std::string type = body.value("type", std::string());
  if (type != "dca1000" && type != "replay")
    return pipeline::fail(error_kind::invalid_argument, "type must be \"dca1000\" or \"replay\"", "field 'type'");
  if (!body.contains("cfg") || !body["cfg"].is_string() || body["cfg"].get<std::string>().empty())
    return pipeline::fail(error_kind::invalid_argument, "cfg must be the radar's .cfg text", "field 'cfg'");
  auto e = std::make_shared<source_entry>();
  e->type = type;
  e->cfg_text = body["cfg"].get<std::string>();
  e->cfg_name = body.contains("cfg_name") && body["cfg_name"].is_string() ? body["cfg_name"].get<std::string>() : "source.cfg";
  auto cfg = pipeline::parse_config(e->cfg_text, e->cfg_name);
  if (!cfg) return tl::unexpected(cfg.error());
  e->cfg = std::move(*cfg);
  if (e->cfg.derived.bytes_per_frame == 0) return pipeline::fail(error_kind::invalid_config, "the cfg describes frames of 0 bytes", e->cfg_name);

  auto average = count_of(body, "average", 1, 1, max_frames_per_request);
  auto every = count_of(body, "identify_every", 0, 0, 100000);
  auto id_frames = count_of(body, "identify_frames", 8, 1, max_frames_per_request);
  auto lossy = flag_of(body, "include_lossy", false);
  for (const auto* r : {&average, &every, &id_frames})
    if (!*r) return tl::unexpected(r->error());
  if (!lossy) return tl::unexpected(lossy.error());
  e->average = *average;
  e->identify_every = *every;
  e->identify_frames = *id_frames;
  e->include_lossy = *lossy;
  if (body.contains("options")) {
    if (!body["options"].is_object()) return pipeline::fail(error_kind::invalid_argument, "options must be an object", "field 'options'");
    if (body["options"].value("layout", std::string()) == "auto")
      return pipeline::fail(error_kind::invalid_argument, "layout auto needs a whole capture; give raw or delaned for a live source", "field 'options'");
    if (auto r = measure_options_from_json(body["options"], e->measure); !r) return tl::unexpected(r.error());
  }
  if (body.contains("geometry") && !body["geometry"].is_null()) {
    auto g = pipeline::geometry_from_json(body["geometry"]);
    if (!g) return pipeline::fail(error_kind::invalid_argument, g.error(), "field 'geometry'");
    e->geometry = *g;
  }
  if (body.contains("background")) {
    if (!body["background"].is_string()) return pipeline::fail(error_kind::invalid_argument, "background must be a capture path on the daemon's host", "field 'background'");
    auto bg = pipeline::read_capture(body["background"].get<std::string>());
    if (!bg) return tl::unexpected(bg.error());
    e->background = std::move(*bg);
  }
  if (body.contains("calibration") && !body["calibration"].is_null()) {
    if (!body["calibration"].is_number_integer()) return pipeline::fail(error_kind::invalid_argument, "calibration must be a calibration id", "field 'calibration'");
    e->calibration_id = body["calibration"].get<long long>();
  }
  // The calibration: the one named, else the active one (none = uncalibrated, flagged).
  auto cal = s_.on_db([this, id = e->calibration_id]() -> pipeline::result<std::optional<calibration_record>> {
    std::optional<long long> use = id;
    if (!use) {
      auto a = s_.history->active_calibration();
      if (!a) return tl::unexpected(from_store(a.error()));
      use = *a;
    }
    if (!use) return std::optional<calibration_record>{};
    auto c = s_.history->get_calibration(*use);
    if (!c) return tl::unexpected(from_store(c.error()));
    return std::optional<calibration_record>(std::move(*c));
  });
  if (!cal) return tl::unexpected(cal.error());
  if (*cal) {
    auto c = pipeline::calibration_from_json((*cal)->calibration, "calibration " + std::to_string((*cal)->id));
    if (!c) return pipeline::fail(error_kind::internal, c.error());
    if (auto ok = pipeline::check_calibration(*c, e->cfg, e->measure, "calibration " + std::to_string((*cal)->id)); !ok)
      return tl::unexpected(ok.error());
    e->calibration = std::move(*c);
    e->calibration_id = (*cal)->id;
    e->calibration_name = "calibration " + std::to_string((*cal)->id) + " (" + (*cal)->name + ")";
  }
  e->spec = body;
  e->spec.erase("cfg");
  e->spec["cfg_name"] = e->cfg_name;
  return e;
}

void source_registry::on_frame(const std::shared_ptr<source_entry>& e, const ingest::source_frame& f) {
  std::vector<frame_copy> to_analyze;
  std::vector<std::shared_ptr<frame_wait>> finished;
  {
    std::lock_guard lk(e->mu);
    frame_copy c;
    if (!e->spare.empty()) {
      c = std::move(e->spare.back());
      e->spare.pop_back();
    }
    c.number = f.number;
    c.lost_bytes = f.lost_bytes;
    c.complete_at = f.complete_at;
    c.bytes.assign(f.bytes.begin(), f.bytes.end());
    const bool usable = f.lost_bytes == 0 || e->include_lossy;
    if (usable) {
      for (auto& w : e->waits) {
        if (w->got.size() < w->need) w->got.push_back(c);
        if (w->got.size() == w->need) finished.push_back(w);
      }
      std::erase_if(e->waits, [](const auto& w) { return w->got.size() >= w->need; });
      e->recent.push_back(c);
      while (e->recent.size() > e->keep()) {
        e->spare.push_back(std::move(e->recent.front()));
        e->recent.pop_front();
      }
      e->block.push_back(std::move(c));
      if (e->block.size() >= e->average) {
        if (e->busy) {
          // The worker is still on an earlier block: this one waits, up to max_pending blocks;
          // beyond that the oldest waiting block is dropped and counted, never queued without bound.
          e->pending.push_back(std::move(e->block));
          e->block.clear();
          while (e->pending.size() > max_pending) {
            e->skipped += e->pending.front().size();
            e->pending.pop_front();
          }
        } else {
          e->busy = true;
          to_analyze = std::move(e->block);
          e->block.clear();
        }
      }
    } else {
      ++e->excluded;  // a frame with loss is left out unless include_lossy
      e->spare.push_back(std::move(c));
    }
    while (e->spare.size() > 4) e->spare.pop_back();
  }
  for (auto& w : finished) {
    boost::asio::post(s_.workers, [w] { w->done(std::move(w->got)); });
  }
  if (!to_analyze.empty()) {
    boost::asio::post(s_.workers, [this, e, frames = std::move(to_analyze)]() mutable { analyze_block(e, std::move(frames)); });
  }
}

void source_registry::analyze_block(const std::shared_ptr<source_entry>& e, std::vector<frame_copy> frames) {
  const auto t0 = clock_type::now();
  const std::uint64_t first = frames.front().number, last = frames.back().number;
  std::uint64_t lost = 0;
  for (const auto& f : frames) lost += f.lost_bytes;
  pipeline::result<pipeline::analysis> a = pipeline::fail(error_kind::internal, "not analysed");
  bool stale = false;
  std::optional<pipeline::capture_data> background;
  std::optional<dsp::calibration> calibration;
  std::string calibration_name;
  {
    std::lock_guard lk(e->mu);
    stale = std::exchange(e->analyzer_stale, false);
    if (stale || !e->analyzer) background = e->background, calibration = e->calibration, calibration_name = e->calibration_name;
  }
  if (stale || !e->analyzer) {
    // FFTW plans, the background model and the calibration check: once, not per frame.
    e->analyzer.reset();
    pipeline::analyze_options ao;
    ao.measure = e->measure;
    ao.geometry = e->geometry;
    ao.calibration = calibration;
    ao.calibration_name = calibration_name;
    ao.background = background ? &*background : nullptr;
    auto made = pipeline::frame_analyzer::create(e->cfg, ao);
    if (made) e->analyzer = std::move(*made);
    else a = tl::unexpected(made.error());
  }
  const bool maps_due = t0 - e->last_maps >= std::chrono::milliseconds(200);  // ≤ 5 map messages/s per source
  if (e->analyzer) {
    e->analyzer->set_maps(maps_due);
    std::vector<std::span<const std::byte>> spans;
    spans.reserve(frames.size());
    for (const auto& f : frames) spans.emplace_back(f.bytes);
    a = e->analyzer->analyze(spans, e->id + " frames " + std::to_string(first) + "–" + std::to_string(last));
  }
  const double dsp_ms = std::chrono::duration<double, std::milli>(clock_type::now() - t0).count();
  bool identify_due = false;
  {
    std::lock_guard lk(e->mu);
    push_bounded(e->dsp_ms, dsp_ms / static_cast<double>(frames.size()));
    if (!a) {
      ++e->failed;
      e->last_error = a.error().text();
    } else {
      e->analyzed += frames.size();
      e->last_error.clear();
      if (maps_due) e->last_maps = t0;
    }
    e->since_identify += frames.size();
    if (e->identify_every > 0 && e->since_identify >= e->identify_every && !e->identify_busy) identify_due = true;
  }
  if (a) {
    json out = pipeline::analysis_to_json(*a);
    json msg = {{"source", e->id}, {"frame", last}, {"frames", {first, last}}, {"parameters", out["parameters"]},
                {"uncertainty", out["uncertainty"]}, {"flags", out["flags"]}};
    if (lost) msg["loss"] = {{"bytes", lost}};
    s_.hub.broadcast("parameters", msg, msg_priority::normal);
    if (a->maps) {
      json maps = {{"source", e->id}, {"frame", last}, {"rd", pipeline::map_to_json(a->maps->rd)}, {"ra", pipeline::map_to_json(a->maps->ra)},
                   {"target", {{"range_m", a->em.range_m}, {"angle_deg", a->em.angle_deg}, {"velocity_mps", a->em.velocity_mps}}}};
      if (lost) maps["loss"] = {{"bytes", lost}};
      s_.hub.broadcast("maps", maps, msg_priority::bulk);
    }
    const double latency = std::chrono::duration<double, std::milli>(clock_type::now() - frames.back().complete_at).count();
    std::lock_guard lk(e->mu);
    push_bounded(e->latency_ms, latency, 1024);
  }
  s_.metrics.histogram("llmaterial_live_frame_ms", "Live source: frame complete to parameters sent", {1, 2.5, 5, 10, 25, 50, 100, 250, 1000})
      .with({})
      .observe(std::chrono::duration<double, std::milli>(clock_type::now() - frames.back().complete_at).count());
  if (identify_due) {
    std::vector<frame_copy> recent;
    {
      std::lock_guard lk(e->mu);
      const std::size_t n = std::min(e->identify_frames, e->recent.size());
      recent.assign(e->recent.end() - static_cast<std::ptrdiff_t>(n), e->recent.end());
      e->since_identify = 0;
    }
    start_identify(e, std::move(recent), nullptr);
  }
  std::vector<frame_copy> next;
  bool send_status = false;
  {
    std::lock_guard lk(e->mu);
    for (auto& f : frames) e->spare.push_back(std::move(f));
    while (e->spare.size() > 4) e->spare.pop_back();
    if (!e->pending.empty()) {
      next = std::move(e->pending.front());
      e->pending.pop_front();
    } else {
      e->busy = false;
      send_status = std::exchange(e->status_when_idle, false);
    }
  }
  if (!next.empty()) {
    // The next waiting block, as a new task: other work on the pool gets its turn in between.
    boost::asio::post(s_.workers, [this, e, next = std::move(next)]() mutable { analyze_block(e, std::move(next)); });
    return;
  }
  if (send_status) broadcast_status(*e);  // the source's final state, after its last parameters
}

void source_registry::start_identify(const std::shared_ptr<source_entry>& e, std::vector<frame_copy> frames, const reply_fn* reply) {
  auto refuse = [&](const error& err) {
    if (reply) (*reply)(error_reply(err));
    else {
      std::lock_guard lk(e->mu);
      ++e->identify_skipped;
    }
  };
  if (frames.empty()) return refuse({error_kind::unavailable, "the source has no usable frame yet", e->id});
  if (s_.stopping) return refuse({error_kind::unavailable, "the daemon is shutting down", ""});
  if (s_.jobs_in_flight.fetch_add(1) >= s_.settings.max_jobs) {
    s_.jobs_in_flight.fetch_sub(1);
    return refuse({error_kind::unavailable, "too many jobs in flight (" + std::to_string(s_.settings.max_jobs) + ", max_jobs); retry shortly", ""});
  }
  {
    std::lock_guard lk(e->mu);
    e->identify_busy = true;
  }
  measurement_request req;
  const std::uint64_t first = frames.front().number, last = frames.back().number;
  req.capture = capture_of(frames, e->id + " frames " + std::to_string(first) + "–" + std::to_string(last));
  req.cfg_text = e->cfg_text;
  req.cfg_name = e->cfg_name;
  {
    std::lock_guard lk(e->mu);
    req.background = e->background;
    req.calibration_id = e->calibration_id;
  }
  req.geometry = e->geometry;
  req.measure = e->measure;
  req.async = true;
  req.input_hashes["capture"] = hash_of({reinterpret_cast<const char*>(req.capture.bytes.data()), req.capture.bytes.size()});
  req.input_hashes["config"] = hash_of(e->cfg_text);
  const json tags = {{"source", e->id}, {"frames", {first, last}}};
  reply_fn answer = reply ? *reply : reply_fn([](http_reply) {});
  boost::asio::post(s_.workers, [this, e, req = std::move(req), answer, tags]() mutable {
    try {
      run_measurement_job(s_, std::move(req), true, true, answer, 0, 0, tags);
    } catch (const std::exception& ex) {
      spdlog::error("identify for source {}: {}", e->id, ex.what());
    }
    std::lock_guard lk(e->mu);
    e->identify_busy = false;
  });
}

void source_registry::wait_frames(const std::shared_ptr<source_entry>& e, std::size_t n,
                                  std::function<void(pipeline::result<std::vector<frame_copy>>)> done) {
  auto w = std::make_shared<frame_wait>();
  w->need = n;
  const double period_s = std::max(0.001, e->cfg.frame.periodicity_ms / 1000.0);
  w->deadline = clock_type::now() + std::chrono::milliseconds(static_cast<long long>(3000 + 3000 * period_s * static_cast<double>(n)));
  w->done = std::move(done);
  std::lock_guard lk(e->mu);
  e->waits.push_back(std::move(w));
}

json source_registry::status_json(source_entry& e) {
  const auto st = e.src->status();
  const auto& c = st.counters;
  json counters = {{"packets", c.packets}, {"bytes", c.bytes}, {"lost_packets", c.lost_packets}, {"lost_bytes", c.lost_bytes},
                   {"out_of_order", c.out_of_order}, {"duplicates", c.duplicates}, {"frames", c.frames},
                   {"frames_with_loss", c.frames_with_loss}, {"fps", st.fps}, {"kernel_drops", c.kernel_drops},
                   {"invalid", c.invalid}, {"foreign", c.foreign}, {"late", c.late}, {"restarts", c.restarts}};
  json j = {{"id", e.id}, {"type", e.type}, {"state", std::string(ingest::to_string(st.state))},
            {"error", st.error.empty() ? json(nullptr) : json(st.error)}};
  std::lock_guard lk(e.mu);
  counters["dsp_ms_p50"] = percentile(e.dsp_ms, 0.5);
  counters["frames_analyzed"] = e.analyzed;
  counters["frames_skipped"] = e.skipped;
  counters["frames_excluded"] = e.excluded;
  counters["analysis_failures"] = e.failed;
  counters["latency_ms_p50"] = percentile(e.latency_ms, 0.5);
  counters["latency_ms_p99"] = percentile(e.latency_ms, 0.99);
  j["counters"] = counters;
  j["warnings"] = st.warnings;
  j["analysis_error"] = e.last_error.empty() ? json(nullptr) : json(e.last_error);
  j["spec"] = e.spec;
  j["calibration"] = e.calibration_id ? json(*e.calibration_id) : json(nullptr);
  j["background"] = e.background ? json(e.background->name) : json(nullptr);
  if (e.type == "dca1000") {
    j["fpga_version"] = st.fpga_version.empty() ? json(nullptr) : json(st.fpga_version);
    j["receive_buffer_bytes"] = st.receive_buffer_bytes;
  } else {
    j["loops"] = st.replayed_loops;
  }
  return j;
}

void source_registry::broadcast_status(source_entry& e) {
  json j = status_json(e);
  // "type" is the message's own: the source's type goes as source_type.
  j["source"] = j["id"];
  j["source_type"] = j["type"];
  j.erase("type");
  j.erase("spec");
  s_.hub.broadcast("source_status", j, msg_priority::normal);
}

void source_registry::tick_loop() {
  std::unique_lock lk(mu_);
  while (!stopped_) {
    cv_.wait_for(lk, std::chrono::seconds(1));
    if (stopped_) break;
    std::vector<std::shared_ptr<source_entry>> all;
    for (auto& [id, e] : entries_) all.push_back(e);
    lk.unlock();
    const auto now = clock_type::now();
    for (auto& e : all) {
      const auto state = e->src->status().state;
      const bool over = state == ingest::source_state::stopped || state == ingest::source_state::error;
      if (!over || !e->final_status_sent) broadcast_status(*e);
      if (over) e->final_status_sent = true;
      // Requests for frames that never came: answered with the reason, never left hanging.
      std::vector<std::shared_ptr<frame_wait>> expired;
      {
        std::lock_guard el(e->mu);
        for (auto& w : e->waits)
          if (now > w->deadline || over) expired.push_back(w);
        std::erase_if(e->waits, [&](const auto& w) { return std::find(expired.begin(), expired.end(), w) != expired.end(); });
      }
      for (auto& w : expired) {
        const std::string why = over ? "the source is " + std::string(ingest::to_string(state)) : "no usable frame arrived in time";
        boost::asio::post(s_.workers, [w, why, id = e->id] {
          w->done(pipeline::fail(error_kind::unavailable, why + " (" + std::to_string(w->got.size()) + " of " + std::to_string(w->need) + " frames)", id));
        });
      }
    }
    lk.lock();
  }
}

void source_registry::handle(http_in& in, const reply_fn& reply) {
  const std::string& p = in.path;
  const std::string& m = in.method;
  auto not_allowed = [&](const char* allow) {
    http_reply r = error_reply({error_kind::method_not_allowed, "use " + std::string(allow), p});
    r.headers.emplace_back("Allow", allow);
    reply(std::move(r));
  };
  if (p == "/sources") {
    if (m == "GET") {
      std::vector<std::shared_ptr<source_entry>> all;
      {
        std::lock_guard lk(mu_);
        for (const auto& id : order_) all.push_back(entries_[id]);
      }
      json list = json::array();
      for (auto& e : all) list.push_back(status_json(*e));
      return reply(json_reply(200, {{"sources", list}}));
    }
    if (m != "POST") return not_allowed("GET, POST");
    json body = json::parse(in.body, nullptr, false);
    if (body.is_discarded()) return reply(error_reply({error_kind::invalid_argument, "the body is not valid JSON", "body"}));
    // Reading a background file and the calibration (database thread) are blocking: on a worker.
    boost::asio::post(s_.workers, [this, body = std::move(body), reply]() {
      try {
        {
          std::lock_guard lk(mu_);
          std::size_t running = 0;
          for (auto& [id, e] : entries_) {
            const auto st = e->src->status().state;
            running += st != ingest::source_state::stopped && st != ingest::source_state::error;
          }
          if (stopped_ || s_.stopping) return reply(error_reply({error_kind::unavailable, "the daemon is shutting down", ""}));
          if (running >= max_sources)
            return reply(error_reply({error_kind::unavailable, "already " + std::to_string(max_sources) + " running sources; DELETE one first", ""}));
        }
        auto made = create(body);
        if (!made) return reply(error_reply(made.error()));
        auto e = *made;
        {
          std::lock_guard lk(mu_);
          e->id = "src-" + std::to_string(next_id_++);
        }
        std::weak_ptr<source_entry> weak = e;
        auto on_frame = [this, weak](const ingest::source_frame& f) {
          if (auto sp = weak.lock()) this->on_frame(sp, f);
        };
        auto on_state = [this, weak](ingest::source_state st) {
          auto sp = weak.lock();
          if (!sp || !sp->ready) return;
          if (st == ingest::source_state::stopped || st == ingest::source_state::error) {
            // The final status comes after the last frame's parameters: deferred while busy.
            std::lock_guard lk(sp->mu);
            if (sp->busy) {
              sp->status_when_idle = true;
              return;
            }
          }
          broadcast_status(*sp);
        };
        const std::size_t frame_bytes = e->cfg.derived.bytes_per_frame;
        if (e->type == "dca1000") {
          ingest::dca1000_source_options o;
          auto dca_ip = ip_of(body, "dca_ip", o.address.dca_ip);
          auto host_ip = ip_of(body, "host_ip", o.address.host_ip);
          auto cport = port_of(body, "config_port", o.address.config_port);
          auto dport = port_of(body, "data_port", o.address.data_port);
          auto delay = number_of(body, "packet_delay_us", o.packets.delay_us, 5, 500);
          auto grace = number_of(body, "stop_grace_ms", 2000, 0, 10000);
          if (!dca_ip) return reply(error_reply(dca_ip.error()));
          if (!host_ip) return reply(error_reply(host_ip.error()));
          if (!cport) return reply(error_reply(cport.error()));
          if (!dport) return reply(error_reply(dport.error()));
          if (!delay) return reply(error_reply(delay.error()));
          if (!grace) return reply(error_reply(grace.error()));
          if (*cport == *dport) return reply(error_reply({error_kind::invalid_argument, "config_port and data_port must differ", "field 'data_port'"}));
          if (body.contains("serial_port")) {
            if (!body["serial_port"].is_string() || body["serial_port"].get<std::string>().empty())
              return reply(error_reply({error_kind::invalid_argument, "serial_port must be the radar's CLI port, e.g. /dev/ttyACM0", "field 'serial_port'"}));
            // The radar's CLI, opened on the source's thread when it configures.
            o.radar = ingest::serial_radar_hooks(body["serial_port"].get<std::string>(), e->cfg_text, e->cfg_name);
          }
          o.address = {*dca_ip, *host_ip, *cport, *dport};
          o.packets.delay_us = *delay;
          o.stop_grace = std::chrono::milliseconds(static_cast<long long>(*grace));
          o.frame_bytes = frame_bytes;
          e->src = ingest::start_dca1000_source(std::move(o), on_frame, on_state);
        } else {
          if (!body.contains("capture") || !body["capture"].is_string())
            return reply(error_reply({error_kind::invalid_argument, "capture must be the path of a capture (or a folder of captures) on the daemon's host", "field 'capture'"}));
          auto speed = number_of(body, "speed", 1.0, 0.01, 100);
          auto loop = flag_of(body, "loop", false);
          if (!speed) return reply(error_reply(speed.error()));
          if (!loop) return reply(error_reply(loop.error()));
          auto files = ingest::replay_files(body["capture"].get<std::string>());
          if (!files) return reply(error_reply(files.error()));
          ingest::replay_options o;
          o.capture = body["capture"].get<std::string>();
          o.cfg = e->cfg;
          o.frame_period_s = e->cfg.frame.periodicity_ms / 1000.0;
          o.speed = *speed;
          o.loop = *loop;
          e->src = ingest::start_replay_source(std::move(o), on_frame, on_state);
        }
        e->ready = true;  // callbacks from now on may look at src
        {
          std::lock_guard lk(mu_);
          entries_[e->id] = e;
          order_.push_back(e->id);
          // Bounded: the oldest finished sources go first.
          while (order_.size() > max_kept_sources) {
            auto it = std::find_if(order_.begin(), order_.end(), [&](const std::string& id) {
              const auto st = entries_[id]->src->status().state;
              return st == ingest::source_state::stopped || st == ingest::source_state::error;
            });
            if (it == order_.end()) break;
            entries_.erase(*it);
            order_.erase(it);
          }
        }
        reply(json_reply(201, {{"id", e->id}, {"type", e->type}, {"state", std::string(ingest::to_string(e->src->status().state))}}));
      } catch (const std::exception& ex) {
        reply(error_reply({error_kind::internal, ex.what(), "/sources"}));
      }
    });
    return;
  }
  // /sources/{id}[/action]
  std::string rest = p.substr(std::string("/sources/").size());
  std::string action;
  if (auto slash = rest.find('/'); slash != std::string::npos) {
    action = rest.substr(slash + 1);
    rest = rest.substr(0, slash);
  }
  auto e = find(rest);
  if (!e) return reply(error_reply({error_kind::not_found, "no such source", p}));
  if (action.empty()) {
    if (m == "GET") return reply(json_reply(200, status_json(*e)));
    if (m != "DELETE") return not_allowed("GET, DELETE");
    // Stopping waits for RECORD_STOP and the final packet's grace: off the io thread.
    boost::asio::post(s_.workers, [this, e, reply] {
      e->src->stop();
      e->src->join();
      broadcast_status(*e);
      e->final_status_sent = true;
      json j = status_json(*e);
      {
        std::lock_guard lk(mu_);
        entries_.erase(e->id);
        std::erase(order_, e->id);
      }
      reply(json_reply(200, j));
    });
    return;
  }
  if (m != "POST") return not_allowed("POST");
  json body = in.body.empty() ? json::object() : json::parse(in.body, nullptr, false);
  if (body.is_discarded() || !body.is_object()) return reply(error_reply({error_kind::invalid_argument, "the body must be a JSON object (or empty)", "body"}));
  if (action == "identify") {
    auto n = count_of(body, "frames", e->identify_frames, 1, max_frames_per_request);
    if (!n) return reply(error_reply(n.error()));
    std::vector<frame_copy> recent;
    {
      std::lock_guard lk(e->mu);
      const std::size_t k = std::min(*n, e->recent.size());
      recent.assign(e->recent.end() - static_cast<std::ptrdiff_t>(k), e->recent.end());
    }
    return start_identify(e, std::move(recent), &reply);
  }
  if (action == "background") {
    auto n = count_of(body, "frames", 16, 1, max_frames_per_request);
    if (!n) return reply(error_reply(n.error()));
    // The next N frames are the empty scene: the user has just cleared it.
    return wait_frames(e, *n, [this, e, reply](pipeline::result<std::vector<frame_copy>> frames) {
      if (!frames) return reply(error_reply(frames.error()));
      auto cap = capture_of(*frames, e->id + " background (frames " + std::to_string(frames->front().number) + "–" +
                                         std::to_string(frames->back().number) + ")");
      const std::string name = cap.name;
      {
        std::lock_guard lk(e->mu);
        e->background = std::move(cap);
        e->analyzer_stale = true;
      }
      reply(json_reply(200, {{"id", e->id}, {"background", name}, {"frames", frames->size()}}));
    });
  }
  if (action == "calibration") {
    auto n = count_of(body, "frames", 16, 1, max_frames_per_request);
    auto d = number_of(body, "sphere_diameter_m", 0, 0, 10);
    if (!n) return reply(error_reply(n.error()));
    if (!d) return reply(error_reply(d.error()));
    if (!(*d > 0)) return reply(error_reply({error_kind::invalid_argument, "sphere_diameter_m (metres, > 0) is required", "field 'sphere_diameter_m'"}));
    const std::string name = body.contains("name") && body["name"].is_string() ? body["name"].get<std::string>() : "live sphere (" + e->id + ")";
    auto activate = flag_of(body, "activate", true);
    if (!activate) return reply(error_reply(activate.error()));
    return wait_frames(e, *n, [this, e, reply, diameter = *d, name, make_active = *activate](pipeline::result<std::vector<frame_copy>> frames) {
      if (!frames) return reply(error_reply(frames.error()));
      const auto cap = capture_of(*frames, e->id + " sphere (frames " + std::to_string(frames->front().number) + "–" +
                                               std::to_string(frames->back().number) + ")");
      std::optional<pipeline::capture_data> bg;
      {
        std::lock_guard lk(e->mu);
        bg = e->background;
      }
      auto cal = pipeline::calibrate(e->cfg, cap, bg ? &*bg : nullptr, e->measure, diameter);
      if (!cal) return reply(error_reply(cal.error()));
      auto stored = s_.on_db([&]() -> pipeline::result<long long> {
        calibration_record rec;
        rec.name = name;
        rec.k_m2 = cal->k_m2;
        rec.fingerprint = cal->fingerprint;
        rec.calibration = pipeline::calibration_to_json(*cal);
        auto id = s_.history->add_calibration(rec);
        if (!id) return tl::unexpected(from_store(id.error()));
        if (make_active)
          if (auto r = s_.history->set_active_calibration(*id); !r) return tl::unexpected(from_store(r.error()));
        return *id;
      });
      if (!stored) return reply(error_reply(stored.error()));
      {
        std::lock_guard lk(e->mu);
        e->calibration = *cal;
        e->calibration_id = *stored;
        e->calibration_name = "calibration " + std::to_string(*stored) + " (" + name + ")";
        e->analyzer_stale = true;
      }
      reply(json_reply(201, {{"id", *stored}, {"name", name}, {"active", make_active}, {"calibration", pipeline::calibration_to_json(*cal)}}));
    });
  }
  reply(error_reply({error_kind::not_found, "no such action (identify, background, calibration)", p}));
}

void start_sources(daemon_state& s) { s.sources = std::make_shared<source_registry>(s); }

void stop_sources(daemon_state& s) {
  if (s.sources) s.sources->stop_all();
}

void handle_sources(daemon_state& s, http_in& in, const reply_fn& reply) {
  if (!s.sources) return reply(error_reply({error_kind::unavailable, "live sources are not running", in.path}));
  s.sources->handle(in, reply);
}

}  // namespace llmaterial::daemon::detail
