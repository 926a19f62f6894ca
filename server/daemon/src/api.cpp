// The daemon's routes (docs/api.md). handle() runs on an io thread and only parses and routes:
// DSP work goes to the worker pool, SQLite to the one database thread, replies back through
// reply_fn. Every route's failure goes through error_reply: {"error": {"type", "message"}}.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include <spdlog/spdlog.h>

#include "daemon_internal.hpp"
#include "llmaterial/daemon/multipart.hpp"
#include "llmaterial/dsp/simulator.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/rag/sha256.hpp"

namespace llmaterial::daemon::detail {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::error;
using pipeline::error_kind;

// `serve --demo`: where its dataset is on this host, so that a page can start a replay of it.
static json demo_json(const daemon_settings& st) {
  if (!st.demo) return nullptr;
  const fs::path dir = st.data_dir / "demo";
  std::error_code ec;
  json objects = json::array();
  std::vector<fs::path> found;
  for (const auto& d : fs::directory_iterator(dir / "objects", ec))
    if (fs::is_regular_file(d.path() / "capture.bin", ec)) found.push_back(d.path());
  std::sort(found.begin(), found.end());
  for (const auto& d : found) {
    json geometry = nullptr;
    if (auto g = pipeline::read_text_file(d / "geometry.json"); g) {
      auto parsed = json::parse(*g, nullptr, false);
      if (!parsed.is_discarded()) geometry = parsed;
    }
    objects.push_back({{"name", d.filename().string()}, {"capture", (d / "capture.bin").string()}, {"geometry", geometry}});
  }
  auto cfg = pipeline::read_text_file(dir / "radar.cfg");
  return {{"dir", dir.string()}, {"background", (dir / "background.bin").string()}, {"cfg", (dir / "radar.cfg").string()},
          {"cfg_text", cfg ? json(*cfg) : json(nullptr)}, {"objects", objects}};
}

unsigned http_status(error_kind kind) noexcept {
  switch (kind) {
    case error_kind::invalid_argument: return 400;
    case error_kind::invalid_config: return 422;
    case error_kind::invalid_capture: return 422;
    case error_kind::invalid_document: return 415;
    case error_kind::mismatch: return 409;
    case error_kind::no_target: return 422;
    case error_kind::not_found: return 404;
    case error_kind::io: return 500;
    case error_kind::storage: return 500;
    case error_kind::backend: return 502;
    case error_kind::device: return 502;
    case error_kind::unavailable: return 503;
    case error_kind::too_large: return 413;
    case error_kind::unauthorized: return 401;
    case error_kind::method_not_allowed: return 405;
    case error_kind::internal: return 500;
  }
  return 500;
}

http_reply json_reply(unsigned status, const json& body) {
  http_reply r;
  r.status = status;
  r.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

json error_json(const error& e) {
  if (e.kind == error_kind::storage || e.kind == error_kind::internal || e.kind == error_kind::io) {
    // The detail (file paths, SQLite's words) goes to the log, not to a client.
    spdlog::error("{}: {}", pipeline::to_string(e.kind), e.text());
    return {{"type", std::string(pipeline::to_string(e.kind))},
            {"message", e.kind == error_kind::internal ? "internal error (see the daemon's log)" : "the daemon's storage failed (see its log)"}};
  }
  return {{"type", std::string(pipeline::to_string(e.kind))}, {"message", e.text()}};
}

http_reply error_reply(const error& e) {
  http_reply r = json_reply(http_status(e.kind), {{"error", error_json(e)}});
  if (e.kind == error_kind::unavailable) r.headers.emplace_back("Retry-After", "5");
  return r;
}

std::string hash_of(std::string_view bytes) {
  return rag::detail::sha256_hex({reinterpret_cast<const std::byte*>(bytes.data()), bytes.size()});
}

namespace {

/// A whole decimal integer in [lo, hi] (no trailing garbage: "10abc" is refused).
std::optional<long long> parse_int(const std::string& text, long long lo, long long hi) {
  if (text.empty() || text.size() > 18) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (errno || !end || *end != '\0' || v < lo || v > hi) return std::nullopt;
  return v;
}

std::optional<double> parse_number(const std::string& text) {
  if (text.empty() || text.size() > 40) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (!end || *end != '\0' || !std::isfinite(v)) return std::nullopt;
  return v;
}

pipeline::capture_data to_capture(const multipart_part& p, const std::string& fallback_name) {
  pipeline::capture_data c;
  const auto* b = reinterpret_cast<const std::byte*>(p.data.data());
  c.bytes.assign(b, b + p.data.size());
  c.name = p.filename && !p.filename->empty() ? *p.filename : fallback_name;
  return c;
}

pipeline::result<json> parse_json_field(const multipart_part* p, const char* field) {
  if (!p) return json(nullptr);
  json j = json::parse(p->data, nullptr, false);
  if (j.is_discarded()) return pipeline::fail(error_kind::invalid_argument, "is not valid JSON", std::string("field '") + field + "'");
  return j;
}


const std::vector<std::string> kAllowedOptions = {"rag", "llm", "model", "layout", "iq", "top_k", "target_range_m",
                                                  "target_angle_deg", "min_range_m", "max_range_m", "max_angle_deg", "doa"};

const std::vector<std::string> kMeasureOptions = {"layout", "iq", "target_range_m", "target_angle_deg", "min_range_m",
                                                  "max_range_m", "max_angle_deg", "doa"};

/// The options that say how to read a capture and where to look (shared by /analyze, /identify
/// and /calibrations). Errors name the option.
/// A form field given twice is ambiguous: refused, naming it.
pipeline::result<void> reject_duplicates(const std::vector<multipart_part>& parts) {
  for (std::size_t i = 0; i < parts.size(); ++i)
    for (std::size_t k = i + 1; k < parts.size(); ++k)
      if (parts[i].name == parts[k].name)
        return pipeline::fail(error_kind::invalid_argument, "is given more than once", "field '" + parts[i].name + "'");
  return {};
}

pipeline::result<void> apply_measure_options(const json& o, pipeline::measure_options& measure) {
  auto number = [&](const char* key, double& out) -> pipeline::result<bool> {
    if (!o.contains(key)) return false;
    if (!o[key].is_number() || !std::isfinite(o[key].get<double>()))
      return pipeline::fail(error_kind::invalid_argument, std::string(key) + " must be a finite number", "field 'options'");
    out = o[key].get<double>();
    return true;
  };
  if (o.contains("layout")) {
    const std::string l = o["layout"].is_string() ? o["layout"].get<std::string>() : "";
    if (l == "auto") measure.layout.auto_detect = true;
    else if (auto lane = pipeline::lane_layout_from_string(l)) measure.layout.lanes = lane;
    else return pipeline::fail(error_kind::invalid_argument, "layout must be raw, delaned or auto", "field 'options'");
  }
  if (o.contains("iq")) {
    auto iq = pipeline::iq_order_from_string(o["iq"].is_string() ? o["iq"].get<std::string>() : "");
    if (!iq) return pipeline::fail(error_kind::invalid_argument, "iq must be i-first or q-first", "field 'options'");
    measure.layout.iq = iq;
  }
  if (o.contains("doa")) {
    const std::string d = o["doa"].is_string() ? o["doa"].get<std::string>() : "";
    if (d != "capon" && d != "bartlett") return pipeline::fail(error_kind::invalid_argument, "doa must be capon or bartlett", "field 'options'");
    measure.processing.measure.angle_method = d == "bartlett" ? dsp::doa_method::bartlett : dsp::doa_method::capon;
  }
  double v = 0;
  dsp::target_hint hint;
  auto got = number("target_range_m", v);
  if (!got) return tl::unexpected(got.error());
  if (*got) {
    if (!(v > 0)) return pipeline::fail(error_kind::invalid_argument, "target_range_m must be positive", "field 'options'");
    hint.range_m = v;
    measure.hint = hint;
  }
  got = number("target_angle_deg", v);
  if (!got) return tl::unexpected(got.error());
  if (*got) {
    if (!measure.hint) return pipeline::fail(error_kind::invalid_argument, "target_angle_deg needs target_range_m", "field 'options'");
    measure.hint->angle_deg = v;
  }
  double max_angle = 60;
  for (auto [key, dst] : {std::pair{"min_range_m", &measure.window.min_range_m}, std::pair{"max_range_m", &measure.window.max_range_m},
                          std::pair{"max_angle_deg", &max_angle}}) {
    got = number(key, *dst);
    if (!got) return tl::unexpected(got.error());
  }
  if (!(measure.window.min_range_m >= 0) || !(measure.window.max_range_m > measure.window.min_range_m))
    return pipeline::fail(error_kind::invalid_argument, "the search window needs 0 <= min_range_m < max_range_m", "field 'options'");
  if (!(max_angle > 0 && max_angle <= 90)) return pipeline::fail(error_kind::invalid_argument, "max_angle_deg must be in (0, 90]", "field 'options'");
  measure.window.min_angle_deg = -max_angle;
  measure.window.max_angle_deg = max_angle;
  return {};
}

pipeline::result<measurement_request> parse_measurement(const http_in& in, bool identify, const daemon_settings& settings) {
  auto boundary = multipart_boundary(in.content_type);
  if (!boundary) {
    error e{error_kind::invalid_argument, "send multipart/form-data with a 'capture' file field (" + boundary.error().message + ")", ""};
    return tl::unexpected(e);
  }
  multipart_limits limits;
  limits.max_total_bytes = settings.body_limit_bytes;
  auto parts = parse_multipart(in.body, in.content_type, limits);
  if (!parts) return pipeline::fail(error_kind::invalid_argument, parts.error().message + " (byte " + std::to_string(parts.error().offset) + ")");
  for (const auto& p : *parts) {
    static const std::vector<std::string> known = {"capture", "config", "background", "reference", "geometry", "calibration", "options"};
    if (std::find(known.begin(), known.end(), p.name) == known.end())
      return pipeline::fail(error_kind::invalid_argument,
                            "unknown form field '" + p.name + "' (capture, config, background, reference, geometry, calibration, options)");
  }
  if (auto d = reject_duplicates(*parts); !d) return tl::unexpected(d.error());
  measurement_request r;
  const auto* cap = find_part(*parts, "capture");
  if (!cap) return pipeline::fail(error_kind::invalid_argument, "the form field 'capture' (the DCA1000 capture file) is required");
  if (cap->data.empty()) return pipeline::fail(error_kind::invalid_capture, "the capture is empty (0 bytes)", "field 'capture'");
  r.capture = to_capture(*cap, "capture.bin");
  r.input_hashes["capture"] = hash_of(cap->data);
  if (const auto* c = find_part(*parts, "config")) {
    r.cfg_text = c->data;
    r.cfg_name = c->filename && !c->filename->empty() ? *c->filename : "config";
  } else {
    r.cfg_text = std::string(dsp::paper_radar_cfg_text());
    r.cfg_name = "iwr6843isk_paper.cfg (default)";
  }
  r.input_hashes["config"] = hash_of(r.cfg_text);
  if (const auto* b = find_part(*parts, "background")) {
    if (b->data.empty()) return pipeline::fail(error_kind::invalid_capture, "the background capture is empty (0 bytes)", "field 'background'");
    r.background = to_capture(*b, "background.bin");
    r.input_hashes["background"] = hash_of(b->data);
  }
  if (const auto* ref = find_part(*parts, "reference")) {
    if (ref->data.empty()) return pipeline::fail(error_kind::invalid_capture, "the reference capture is empty (0 bytes)", "field 'reference'");
    r.reference = to_capture(*ref, "reference.bin");
    r.input_hashes["reference"] = hash_of(ref->data);
  }
  auto geometry = parse_json_field(find_part(*parts, "geometry"), "geometry");
  if (!geometry) return tl::unexpected(geometry.error());
  if (!geometry->is_null()) {
    auto g = pipeline::geometry_from_json(*geometry);
    if (!g) return pipeline::fail(error_kind::invalid_argument, g.error(), "field 'geometry'");
    r.geometry = *g;
    r.input_hashes["geometry"] = hash_of(find_part(*parts, "geometry")->data);
  }
  if (const auto* c = find_part(*parts, "calibration")) {
    std::string t = c->data;
    while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.pop_back();
    const auto id = parse_int(t, 1, (1LL << 53));
    if (!id)
      return pipeline::fail(error_kind::invalid_argument, "must be a calibration id from GET /calibrations (got '" + t.substr(0, 40) + "')",
                            "field 'calibration'");
    r.calibration_id = *id;
  }
  auto options = parse_json_field(find_part(*parts, "options"), "options");
  if (!options) return tl::unexpected(options.error());
  if (!options->is_null()) {
    const json& o = *options;
    if (!o.is_object()) return pipeline::fail(error_kind::invalid_argument, "must be a JSON object", "field 'options'");
    for (const auto& [k, v] : o.items())
      if (std::find(kAllowedOptions.begin(), kAllowedOptions.end(), k) == kAllowedOptions.end())
        return pipeline::fail(error_kind::invalid_argument, "unknown option '" + k + "'", "field 'options'");
    if (o.contains("rag")) {
      if (!o["rag"].is_boolean()) return pipeline::fail(error_kind::invalid_argument, "rag must be true or false", "field 'options'");
      r.rag = o["rag"].get<bool>();
    }
    if (o.contains("top_k")) {
      if (!o["top_k"].is_number_integer() || o["top_k"].get<long long>() < 1 || o["top_k"].get<long long>() > 50)
        return pipeline::fail(error_kind::invalid_argument, "top_k must be an integer 1..50", "field 'options'");
      r.top_k = o["top_k"].get<int>();
    }
    if (o.contains("model")) {
      if (!o["model"].is_string() || o["model"].get<std::string>().empty() || o["model"].get<std::string>().size() > 200)
        return pipeline::fail(error_kind::invalid_argument, "model must be a model name", "field 'options'");
      if (settings.llm_backend == "builtin")
        return pipeline::fail(error_kind::invalid_argument, "model needs an LLM backend; the daemon runs the built-in reasoner (start it with --llm)",
                              "field 'options'");
      r.model = o["model"].get<std::string>();
    }
    if (o.contains("llm") && (!o["llm"].is_string() || o["llm"].get<std::string>() != settings.llm_backend))
      return pipeline::fail(error_kind::invalid_argument,
                            "llm '" + o["llm"].dump() + "' is not the daemon's backend (" + settings.llm_backend +
                                "); start the daemon with --llm to change it",
                            "field 'options'");
    if (auto m = apply_measure_options(o, r.measure); !m) return tl::unexpected(m.error());
  }
  if (!identify && (options->is_object()) && (options->contains("rag") || options->contains("top_k") || options->contains("model")))
    return pipeline::fail(error_kind::invalid_argument, "rag, top_k and model are options of /identify, not /analyze", "field 'options'");
  return r;
}

json calibration_summary(const calibration_record& c, std::optional<long long> active) {
  return json{{"id", c.id}, {"name", c.name}, {"k_m2", c.k_m2}, {"fingerprint", c.fingerprint},
              {"created_utc", c.created_utc}, {"active", active && *active == c.id},
              {"calibration", c.calibration}};
}

json document_json(const rag::document_info& d) {
  return json{{"id", d.id}, {"name", d.name}, {"title", d.title}, {"format", d.format}, {"pages", d.pages},
              {"chunks", d.chunks}, {"status", "indexed"}, {"added", d.added_utc}, {"builtin", d.builtin},
              {"content_hash", d.content_hash}};
}

}  // namespace

void refresh_catalog(daemon_state& s) {
  auto docs = s.kb->store.list_documents();
  if (!docs) {
    spdlog::warn("listing the knowledge base for GET /kb/documents failed: {}", docs.error().message);
    return;  // the previous list stays
  }
  std::vector<json> list;
  for (const auto& d : *docs) list.push_back(document_json(d));
  s.catalog.set_stored(std::move(list));
}

error from_store(const store_error& e) {
  switch (e.what) {
    case store_error::kind::not_found: return {error_kind::not_found, e.message, ""};
    case store_error::kind::invalid_argument: return {error_kind::invalid_argument, e.message, ""};
    case store_error::kind::storage: break;
  }
  return {error_kind::storage, e.message, ""};
}

namespace {

std::optional<long long> id_from(const std::string& path, const std::string& prefix) {
  if (path.size() <= prefix.size() || path.compare(0, prefix.size(), prefix) != 0) return std::nullopt;
  const std::string rest = path.substr(prefix.size());
  if (rest.empty() || rest.size() > 18 || !std::all_of(rest.begin(), rest.end(), ::isdigit)) return std::nullopt;
  return std::stoll(rest);
}

std::string content_type_of(const fs::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".json") return "application/json";
  return "application/octet-stream";
}

}  // namespace

api::api(daemon_state& s) : s_(s) {}

bool api::authorized(const std::string& authorization, const std::string& cookie) const {
  const std::string& token = s_.settings.token;
  if (token.empty()) return true;
  auto equal = [&token](std::string_view given) {
    // Constant time in the token's length: every byte is compared whatever the first mismatch.
    unsigned diff = static_cast<unsigned>(given.size() ^ token.size());
    for (std::size_t i = 0; i < token.size(); ++i) diff |= static_cast<unsigned char>(token[i]) ^ static_cast<unsigned char>(i < given.size() ? given[i] : 0);
    return diff == 0;
  };
  if (authorization.rfind("Bearer ", 0) == 0 && equal(std::string_view(authorization).substr(7))) return true;
  // Cookie: "a=b; llmaterial_token=T; c=d" — the pair named exactly llmaterial_token.
  std::string_view rest = cookie;
  while (!rest.empty()) {
    const auto semi = rest.find(';');
    std::string_view pair = rest.substr(0, semi);
    while (!pair.empty() && pair.front() == ' ') pair.remove_prefix(1);
    if (pair.rfind("llmaterial_token=", 0) == 0 && equal(pair.substr(17))) return true;
    if (semi == std::string_view::npos) break;
    rest.remove_prefix(semi + 1);
  }
  return false;
}

void api::handle(http_in in, reply_fn reply) {
  auto& s = s_;
  const std::string& m = in.method;
  const std::string& p = in.path;
  auto method_not_allowed = [&](const char* allow) {
    http_reply r = error_reply({error_kind::method_not_allowed, m + " is not allowed here (allowed: " + allow + ")", p});
    r.headers.emplace_back("Allow", allow);
    reply(std::move(r));
  };
  auto on_db = [&s, reply](auto fn) {
    // SQLite work on its own thread; the io thread goes back to serving.
    boost::asio::post(s.db_thread, [fn = std::move(fn), reply]() mutable {
      try {
        reply(fn());
      } catch (const std::exception& e) {
        reply(error_reply({error_kind::internal, e.what(), ""}));
      }
    });
  };

  // A job's admission (analyze, identify, a knowledge upload), on the io thread before anything is
  // queued, so that what waits is bounded by max_jobs: the ?async flag read, a stopping daemon
  // refused, and one slot of jobs_in_flight taken (the job gives it back when it ends; stop()
  // waits for them). Returns whether the client asked for async.
  auto admit_job = [&s](http_in& req) -> pipeline::result<bool> {
    bool async = false;
    if (req.query.count("async")) {
      const std::string& a = req.query["async"];
      if (a != "true" && a != "false" && a != "1" && a != "0")
        return tl::unexpected(error{error_kind::invalid_argument, "async must be true or false (got '" + a.substr(0, 20) + "')", req.path});
      async = a == "true" || a == "1";
    }
    if (s.stopping) return tl::unexpected(error{error_kind::unavailable, "the daemon is shutting down", ""});
    if (s.jobs_in_flight.fetch_add(1) >= s.settings.max_jobs) {
      s.jobs_in_flight.fetch_sub(1);
      return tl::unexpected(error{error_kind::unavailable,
                                  "too many jobs in flight (" + std::to_string(s.settings.max_jobs) + ", max_jobs); retry shortly", ""});
    }
    return async;
  };

  // ---- health and metrics
  if (p == "/sources" || p.rfind("/sources/", 0) == 0) return handle_sources(s, in, reply);
  if (p == "/healthz") {
    if (m != "GET" && m != "HEAD") return method_not_allowed("GET, HEAD");
    const bool pub = in.query.count("_public") > 0;
    json j{{"status", s.stopping ? "stopping" : "ok"}, {"version", LLMATERIAL_VERSION}};
    if (pub) return reply(json_reply(200, j));  // without the token: only that much
    // Store figures on the database thread, the LLM probe on a worker (never on the SQLite thread).
    boost::asio::post(s.probe_thread, [&s, j, reply]() mutable {  // not behind DSP jobs
     try {
      s.on_db([&s, &j] {
        auto docs = s.kb->store.list_documents();
        j["documents"] = docs ? json(docs->size()) : json(nullptr);
        j["chunks"] = s.kb->store.chunk_count();
        auto active = s.history->active_calibration();
        j["active_calibration"] = active && *active ? json(**active) : json(nullptr);
        return 0;
      });
      j["uptime_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - s.started).count();
      j["llm"] = {{"backend", s.settings.llm_backend},
                  {"model", s.settings.llm_backend == "builtin" || s.settings.llm.endpoints.empty()
                                ? json(nullptr)
                                : json(s.settings.llm.endpoints.front().model)}};
      bool any = s.settings.llm_backend == "builtin";
      for (const auto& e : s.settings.llm.endpoints) {
        if (any) break;
        llm::llm_endpoint quick = e;
        quick.connect_timeout_s = std::min(quick.connect_timeout_s, 2.0);
        any = llm::check_health(quick).has_value();
      }
      j["llm"]["reachable"] = any;
      j["jobs_in_flight"] = s.jobs_in_flight.load();
      j["workers"] = s.settings.workers;
      j["demo"] = demo_json(s.settings);
      reply(json_reply(200, j));
     } catch (const std::exception& e) {
      reply(error_reply({error_kind::internal, e.what(), "/healthz"}));
     }
    });
    return;
  }
  if (p == "/metrics") {
    if (m != "GET" && m != "HEAD") return method_not_allowed("GET, HEAD");
    http_reply r;
    r.content_type = std::string(metrics_content_type);
    r.body = s.metrics.render();
    return reply(std::move(r));
  }
  if (p == "/openapi.json") {
    if (m != "GET" && m != "HEAD") return method_not_allowed("GET, HEAD");
    std::ifstream f(fs::path(s.web_dir).parent_path() / "docs" / "openapi.json");
    if (!f) f.open(fs::path(s.web_dir) / "openapi.json");
    std::ostringstream os;
    os << f.rdbuf();
    if (!f) return reply(error_reply({error_kind::not_found, "openapi.json is not installed", s.web_dir}));
    http_reply r;
    r.body = os.str();
    return reply(std::move(r));
  }

  // ---- analyze / identify
  if (p == "/analyze" || p == "/identify") {
    if (m != "POST") return method_not_allowed("POST");
    const bool identify = p == "/identify";
    const auto async = admit_job(in);
    if (!async) return reply(error_reply(async.error()));
    boost::asio::post(s.workers, [&s, in = std::move(in), identify, async = *async, reply]() mutable {
     try {
      // Parsing the upload (multipart, sha256 of each input: a few ms for megabytes) is CPU work:
      // it runs on the worker, never on an io thread.
      const auto parse_start = std::chrono::steady_clock::now();
      const double receive_ms = std::chrono::duration<double, std::milli>(parse_start - in.headers_at).count();
      auto req = parse_measurement(in, identify, s.settings);
      const double parse_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - parse_start).count();
      std::string().swap(in.body);  // the parts hold their own copies: let the upload go
      if (!req) {
        s.jobs_in_flight.fetch_sub(1);
        return reply(error_reply(req.error()));
      }
      run_measurement_job(s, std::move(*req), identify, async, reply, receive_ms, parse_ms, json::object());
     } catch (const std::exception& e) {  // before the job existed (work() catches its own)
      s.jobs_in_flight.fetch_sub(1);
      reply(error_reply({error_kind::internal, e.what(), ""}));
     }
    });
    return;
  }
  if (p.rfind("/jobs/", 0) == 0) {
    if (m != "GET") return method_not_allowed("GET");
    std::lock_guard lk(s.jobs_mu);
    auto it = s.jobs.find(p.substr(6));
    if (it == s.jobs.end()) return reply(error_reply({error_kind::not_found, "no such job (jobs are kept in memory, the last 1000)", p}));
    const job& j = it->second;
    return reply(json_reply(200, {{"job", j.id}, {"kind", j.kind}, {"state", j.state}, {"stage", j.stage},
                                  {"result", j.result}, {"error", j.error}}));
  }

  // ---- history
  if (p == "/identifications") {
    if (m != "GET") return method_not_allowed("GET");
    const auto limit_v = in.query.count("limit") ? parse_int(in.query["limit"], 1, history_store::max_page) : std::optional<long long>(50);
    const auto offset_v = in.query.count("offset") ? parse_int(in.query["offset"], 0, (1LL << 53)) : std::optional<long long>(0);
    if (!limit_v || !offset_v)
      return reply(error_reply({error_kind::invalid_argument, "limit must be an integer 1..1000 and offset an integer >= 0", p}));
    const int limit = static_cast<int>(*limit_v);
    const long long offset = *offset_v;
    return on_db([&s, limit, offset]() {
      auto page = s.history->list_identifications(limit, offset);
      if (!page) return error_reply(from_store(page.error()));
      json items = json::array();
      for (const auto& r : page->items)
        items.push_back({{"id", r.id}, {"created_utc", r.created_utc}, {"kind", r.kind}, {"backend", r.backend},
                         {"material", r.material}, {"category", r.category},
                         {"confidence", r.confidence ? json(*r.confidence) : json(nullptr)}, {"input_hashes", r.input_hashes},
                         {"timings_ms", r.timings_ms}});
      return json_reply(200, {{"identifications", items}, {"total", page->total}, {"limit", limit}, {"offset", offset}});
    });
  }
  if (auto id = id_from(p, "/identifications/")) {
    if (m != "GET") return method_not_allowed("GET");
    return on_db([&s, id = *id]() {
      auto r = s.history->get_identification(id);
      if (!r) return error_reply(from_store(r.error()));
      return json_reply(200, {{"id", r->id}, {"created_utc", r->created_utc}, {"kind", r->kind}, {"backend", r->backend},
                              {"material", r->material}, {"category", r->category},
                              {"confidence", r->confidence ? json(*r->confidence) : json(nullptr)},
                              {"input_hashes", r->input_hashes}, {"timings_ms", r->timings_ms}, {"result", r->result}});
    });
  }

  // ---- knowledge base
  if (p == "/kb/documents") {
    if (m == "GET") return reply(json_reply(200, {{"documents", s.catalog.list()}}));  // never waits for an ingest
    if (m != "POST") return method_not_allowed("GET, POST");
    // An upload is a job like an analysis: it counts against max_jobs, and stop() waits for it.
    const auto async = admit_job(in);
    if (!async) return reply(error_reply(async.error()));
    // The multipart parse (megabytes of PDF) on a worker, the ingest on the database thread.
    boost::asio::post(s.workers, [&s, in = std::move(in), async = *async, reply]() mutable {
      auto done_with = [&s, reply](http_reply r) {
        reply(std::move(r));
        s.jobs_in_flight.fetch_sub(1);
      };
      try {
        auto parts = parse_multipart(in.body, in.content_type);
        std::string().swap(in.body);
        if (!parts)
          return done_with(error_reply({error_kind::invalid_argument, "send multipart/form-data with one or more 'file' fields: " + parts.error().message, ""}));
        auto files = std::make_shared<std::vector<multipart_part>>();
        for (auto& part : *parts) {
          if (part.name != "file") return done_with(error_reply({error_kind::invalid_argument, "unknown form field '" + part.name + "' (upload files as 'file')", ""}));
          if (!part.filename || part.filename->empty()) return done_with(error_reply({error_kind::invalid_argument, "each 'file' field needs a filename", ""}));
          files->push_back(std::move(part));
        }
        if (files->empty()) return done_with(error_reply({error_kind::invalid_argument, "no 'file' field in the upload", ""}));
        auto keys = std::make_shared<std::vector<std::uint64_t>>();
        json queued = json::array();
        for (const auto& f : *files) {
          const std::string name = fs::path(*f.filename).filename().string();
          keys->push_back(s.catalog.queued(name));
          queued.push_back({{"id", nullptr}, {"name", name}, {"status", "queued"}});
        }
        if (async) reply(json_reply(202, {{"documents", queued}}));
        // One transaction per document on the database thread; a bad file is reported and the others go on.
        boost::asio::post(s.db_thread, [&s, files, keys, async, reply]() {
          http_reply rep;
          try {
            json results = json::array();
            bool any_ok = false;
            std::optional<error> first_failure;
            const int total = static_cast<int>(files->size());
            int done = 0;
            for (const auto& f : *files) {
              const std::string name = fs::path(*f.filename).filename().string();
              const std::uint64_t key = (*keys)[static_cast<std::size_t>(done)];
              s.hub.broadcast("kb_progress", {{"document", name}, {"stage", "queued"}, {"file", done + 1}, {"files", total}}, msg_priority::normal);
              // parsing → chunking → embedding (chunks done / total) → indexing, then indexed or failed.
              auto stage = [&s, &name, key, done, total](std::string_view st, std::size_t n, std::size_t of) {
                s.catalog.stage(key, st, n, of);
                s.hub.broadcast("kb_progress", {{"document", name}, {"stage", st}, {"done", n}, {"total", of}, {"file", done + 1}, {"files", total}},
                                msg_priority::normal);
              };
              auto r = pipeline::add_document(*s.kb, {reinterpret_cast<const std::byte*>(f.data.data()), f.data.size()}, name, stage);
              ++done;
              if (!r) {
                if (!first_failure) first_failure = r.error();
                s.catalog.failed(key, error_json(r.error()));
                s.hub.broadcast("kb_progress", {{"document", name}, {"stage", "failed"}, {"file", done}, {"files", total},
                                                {"error", error_json(r.error())}}, msg_priority::must_deliver);
                results.push_back({{"name", name}, {"status", "failed"}, {"error", error_json(r.error())}});
                continue;
              }
              any_ok = true;
              refresh_catalog(s);  // before the entry goes: the document is never missing from the list
              s.catalog.finished(key);
              json d = document_json(r->document);
              d["result"] = r->result == rag::ingest_report::outcome::added ? "added" : r->result == rag::ingest_report::outcome::replaced ? "replaced" : "unchanged";
              d["warnings"] = r->warnings;
              s.hub.broadcast("kb_progress", {{"document", name}, {"stage", "indexed"}, {"file", done}, {"files", total}, {"id", r->document.id},
                                              {"chunks", r->document.chunks}}, msg_priority::must_deliver);
              results.push_back(std::move(d));
            }
            // All failed: the first failure's status and error; some failed: 201 with each file's outcome.
            if (!any_ok) {
              rep = error_reply(*first_failure);
              json body = json::parse(rep.body);
              body["documents"] = results;
              rep.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
            } else {
              rep = json_reply(201, {{"documents", results}});
            }
          } catch (const std::exception& e) {
            for (auto k : *keys) s.catalog.failed(k, {{"type", "internal"}, {"message", e.what()}});
            rep = error_reply({error_kind::internal, e.what(), ""});
          }
          if (!async) reply(std::move(rep));
          s.jobs_in_flight.fetch_sub(1);
        });
      } catch (const std::exception& e) {
        done_with(error_reply({error_kind::internal, e.what(), ""}));
      }
    });
    return;
  }
  if (auto id = id_from(p, "/kb/documents/")) {
    if (m == "GET") {
      if (auto d = s.catalog.stored(*id)) return reply(json_reply(200, *d));
      return reply(error_reply({error_kind::not_found, "no document " + std::to_string(*id), "/kb/documents"}));
    }
    if (m == "DELETE") {
      return on_db([&s, id = *id]() {
        auto docs = s.kb->store.list_documents();
        if (!docs) return error_reply(pipeline::from_rag(docs.error()));
        for (const auto& d : *docs)
          if (d.id == id && d.builtin)
            return error_reply({error_kind::mismatch, "document " + std::to_string(id) + " (" + d.name +
                                                          ") is shipped with LLMaterial and is loaded again at every start; it cannot be removed",
                                "/kb/documents"});
        auto r = s.kb->store.remove_document(id);
        if (!r) return error_reply(pipeline::from_rag(r.error()));
        refresh_catalog(s);
        return json_reply(200, {{"deleted", id}});
      });
    }
    return method_not_allowed("GET, DELETE");
  }
  if (auto id = id_from(p, "/kb/chunks/")) {
    if (m != "GET") return method_not_allowed("GET");
    return on_db([&s, id = *id]() {
      auto c = s.kb->store.get_chunk(id);
      if (!c) return error_reply(pipeline::from_rag(c.error()));
      return json_reply(200, pipeline::chunk_to_json(*c));
    });
  }
  if (p == "/kb/reindex") {
    if (m != "POST") return method_not_allowed("POST");
    return on_db([&s]() {
      auto r = s.kb->store.reindex(*s.kb->embedder);
      if (!r) return error_reply(pipeline::from_rag(r.error()));
      return json_reply(200, {{"chunks", *r}});
    });
  }
  if (p == "/kb/search") {
    if (m != "GET") return method_not_allowed("GET");
    const std::string q = in.query.count("q") ? in.query["q"] : "";
    if (q.find_first_not_of(" \t\r\n") == std::string::npos)
      return reply(error_reply({error_kind::invalid_argument, "q (the search text) is required", "/kb/search"}));
    const auto k_v = in.query.count("k") ? parse_int(in.query["k"], 1, 50) : std::optional<long long>(6);
    std::optional<rag::reflection_target> target;
    bool ok = k_v.has_value();
    if (ok && in.query.count("fresnel")) {
      const auto g = parse_number(in.query["fresnel"]);
      const auto sigma = in.query.count("fresnel_sigma") ? parse_number(in.query["fresnel_sigma"]) : std::optional<double>(0.03);
      ok = g && sigma && *g >= 0 && *g <= 1 && *sigma > 0 && *sigma <= 1;
      if (ok) target = rag::reflection_target{*g, *sigma, *sigma};
    }
    if (!ok)
      return reply(error_reply({error_kind::invalid_argument, "k must be an integer 1..50, fresnel a number in [0, 1], fresnel_sigma in (0, 1]", "/kb/search"}));
    const int k = static_cast<int>(*k_v);
    return on_db([&s, q, k, target]() {
      rag::retrieval_options ro;
      ro.k = k;
      auto hits = rag::hybrid_search(s.kb->store, *s.kb->embedder, q, target, ro);
      if (!hits) return error_reply(pipeline::from_rag(hits.error()));
      json list = json::array();
      for (const auto& h : *hits) list.push_back(pipeline::hit_to_json(h, true));
      return json_reply(200, {{"hits", list}, {"query", q}});
    });
  }

  // ---- calibrations
  if (p == "/calibrations") {
    if (m == "GET") {
      return on_db([&s]() {
        auto list = s.history->list_calibrations();
        if (!list) return error_reply(from_store(list.error()));
        auto active = s.history->active_calibration();
        if (!active) return error_reply(from_store(active.error()));
        json items = json::array();
        for (const auto& c : *list) items.push_back(calibration_summary(c, *active));
        return json_reply(200, {{"calibrations", items}, {"active", *active ? json(**active) : json(nullptr)}});
      });
    }
    if (m != "POST") return method_not_allowed("GET, POST");
    auto parts = parse_multipart(in.body, in.content_type);
    if (!parts) return reply(error_reply({error_kind::invalid_argument, "send multipart/form-data (capture, config, background, sphere_diameter_m, name, options): " + parts.error().message, ""}));
    for (const auto& part : *parts) {
      static const std::vector<std::string> known = {"capture", "config", "background", "sphere_diameter_m", "name", "options"};
      if (std::find(known.begin(), known.end(), part.name) == known.end())
        return reply(error_reply({error_kind::invalid_argument, "unknown form field '" + part.name + "' (capture, config, background, sphere_diameter_m, name, options)", ""}));
    }
    if (auto dup = reject_duplicates(*parts); !dup) return reply(error_reply(dup.error()));
    const auto* cap = find_part(*parts, "capture");
    const auto* dia = find_part(*parts, "sphere_diameter_m");
    if (!cap) return reply(error_reply({error_kind::invalid_argument, "the form field 'capture' (the sphere capture) is required", ""}));
    if (cap->data.empty()) return reply(error_reply({error_kind::invalid_capture, "the sphere capture is empty (0 bytes)", "field 'capture'"}));
    if (!dia) return reply(error_reply({error_kind::invalid_argument, "the form field 'sphere_diameter_m' is required (e.g. 0.063)", ""}));
    std::string dia_text = dia->data;
    while (!dia_text.empty() && std::isspace(static_cast<unsigned char>(dia_text.back()))) dia_text.pop_back();
    const auto d = parse_number(dia_text);
    if (!d || *d <= 0 || *d > 1)
      return reply(error_reply({error_kind::invalid_argument, "must be a diameter in metres in (0, 1]", "field 'sphere_diameter_m'"}));
    // The same options as /analyze for reading the capture (layout, iq, search window, doa).
    pipeline::measure_options measure;
    auto options = parse_json_field(find_part(*parts, "options"), "options");
    if (!options) return reply(error_reply(options.error()));
    if (!options->is_null()) {
      if (!options->is_object()) return reply(error_reply({error_kind::invalid_argument, "must be a JSON object", "field 'options'"}));
      for (const auto& [k, v] : options->items())
        if (std::find(kMeasureOptions.begin(), kMeasureOptions.end(), k) == kMeasureOptions.end())
          return reply(error_reply({error_kind::invalid_argument, "unknown option '" + k + "' for a calibration", "field 'options'"}));
      if (auto r = apply_measure_options(*options, measure); !r) return reply(error_reply(r.error()));
    }
    auto capture = std::make_shared<pipeline::capture_data>(to_capture(*cap, "sphere.bin"));
    std::shared_ptr<pipeline::capture_data> background;
    if (const auto* b = find_part(*parts, "background")) {
      if (b->data.empty()) return reply(error_reply({error_kind::invalid_capture, "the background capture is empty (0 bytes)", "field 'background'"}));
      background = std::make_shared<pipeline::capture_data>(to_capture(*b, "background.bin"));
    }
    const auto* c = find_part(*parts, "config");
    std::string cfg_text = c ? c->data : std::string(dsp::paper_radar_cfg_text());
    std::string cfg_name = c ? (c->filename ? *c->filename : "config") : "iwr6843isk_paper.cfg (default)";
    const auto* nm = find_part(*parts, "name");
    std::string name = nm && !nm->data.empty() ? nm->data.substr(0, 200) : capture->name;
    if (s.stopping) return reply(error_reply({error_kind::unavailable, "the daemon is shutting down", ""}));
    if (s.jobs_in_flight.fetch_add(1) >= s.settings.max_jobs) {
      s.jobs_in_flight.fetch_sub(1);
      return reply(error_reply({error_kind::unavailable, "too many jobs in flight (max_jobs); retry shortly", ""}));
    }
    boost::asio::post(s.workers, [&s, capture, background, cfg_text, cfg_name, name, measure, d = *d, reply]() {
      auto done = [&](http_reply r) {
        reply(std::move(r));
        s.jobs_in_flight.fetch_sub(1);
      };
     try {
      auto cfg = pipeline::parse_config(cfg_text, cfg_name);
      if (!cfg) return done(error_reply(cfg.error()));
      auto cal = pipeline::calibrate(*cfg, *capture, background.get(), measure, d);
      if (!cal) return done(error_reply(cal.error()));
      calibration_record rec;
      rec.name = name;
      rec.k_m2 = cal->k_m2;
      rec.fingerprint = cal->fingerprint;
      rec.calibration = pipeline::calibration_to_json(*cal);
      auto stored = s.on_db([&s, &rec]() -> store_result<calibration_record> {
        auto id = s.history->add_calibration(rec);
        if (!id) return tl::unexpected(id.error());
        return s.history->get_calibration(*id);
      });
      if (!stored) return done(error_reply(from_store(stored.error())));
      done(json_reply(201, calibration_summary(*stored, std::nullopt)));
     } catch (const std::exception& e) {
      done(error_reply({error_kind::internal, e.what(), "/calibrations"}));
     }
    });
    return;
  }
  if (p == "/calibrations/active") {
    if (m != "PUT") return method_not_allowed("PUT");
    const json j = json::parse(in.body, nullptr, false);
    if (!j.is_object() || !j.contains("id") || !j["id"].is_number_integer())
      return reply(error_reply({error_kind::invalid_argument, "send {\"id\": N} with a calibration id from GET /calibrations", p}));
    return on_db([&s, id = j["id"].get<long long>()]() {
      auto r = s.history->set_active_calibration(id);
      if (!r) return error_reply(from_store(r.error()));
      return json_reply(200, {{"active", id}});
    });
  }
  if (auto id = id_from(p, "/calibrations/")) {
    if (m == "DELETE") {
      return on_db([&s, id = *id]() {
        auto r = s.history->remove_calibration(id);
        if (!r) return error_reply(from_store(r.error()));
        return json_reply(200, {{"deleted", id}});
      });
    }
    if (m != "GET") return method_not_allowed("GET, DELETE");
    return on_db([&s, id = *id]() {
      auto c = s.history->get_calibration(id);
      if (!c) return error_reply(from_store(c.error()));
      auto active = s.history->active_calibration();
      return json_reply(200, calibration_summary(*c, active ? *active : std::nullopt));
    });
  }

  // ---- login: the dashboard trades the token for a cookie (HttpOnly, SameSite=Strict)
  if (p == "/login") {
    if (m != "POST") return method_not_allowed("POST");
    const json j = json::parse(in.body, nullptr, false);
    const std::string token = j.is_object() && j.contains("token") && j["token"].is_string() ? j["token"].get<std::string>() : "";
    if (!authorized("Bearer " + token, "")) {
      http_reply r = error_reply({error_kind::unauthorized, "wrong token", "/login"});
      r.headers.emplace_back("WWW-Authenticate", "Bearer");
      return reply(std::move(r));
    }
    http_reply r = json_reply(200, {{"status", "ok"}});
    if (!s.settings.token.empty())
      r.headers.emplace_back("Set-Cookie", "llmaterial_token=" + token + "; Path=/; HttpOnly; SameSite=Strict");
    return reply(std::move(r));
  }

  // ---- static files (the dashboard), from one root, no traversal
  if (m == "GET" || m == "HEAD") {
    std::string rel = p == "/" ? "index.html" : p.substr(1);
    std::error_code ec;
    const fs::path root = fs::weakly_canonical(s.web_dir, ec);
    const fs::path file = fs::weakly_canonical(root / rel, ec);
    const auto rs = root.string(), fsr = file.string();
    if (ec || fsr.compare(0, rs.size(), rs) != 0 || (fsr.size() > rs.size() && fsr[rs.size()] != '/') || rel.find('\0') != std::string::npos)
      return reply(error_reply({error_kind::not_found, "no such file", p}));
    std::ifstream f(file, std::ios::binary);
    if (!f || fs::is_directory(file, ec)) return reply(error_reply({error_kind::not_found, "no such route or file", p}));
    std::ostringstream os;
    os << f.rdbuf();
    http_reply r;
    r.content_type = content_type_of(file);
    r.body = os.str();
    r.headers.emplace_back("Cache-Control", "no-cache");
    return reply(std::move(r));
  }
  reply(error_reply({error_kind::not_found, "no such route", m + " " + p}));
}

pipeline::result<void> measure_options_from_json(const json& options, pipeline::measure_options& measure) {
  return apply_measure_options(options, measure);
}

}  // namespace llmaterial::daemon::detail
