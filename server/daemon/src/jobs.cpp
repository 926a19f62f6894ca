// One analyze or identify job (docs/api.md §4, §13): shared by POST /analyze, POST /identify and
// a live source's "identify now" / "identify every N frames" — one path, the same numbers.
#include <spdlog/spdlog.h>

#include "daemon_internal.hpp"
#include "llmaterial/llm/llm.hpp"
#include "llmaterial/pipeline/contract_json.hpp"

namespace llmaterial::daemon::detail {

using nlohmann::json;
using pipeline::error;
using pipeline::error_kind;

void run_measurement_job(daemon_state& s, measurement_request request, bool identify, bool async, reply_fn reply,
                         double receive_ms, double parse_ms, const json& tags) {
  const std::string job_id = s.job_prefix + std::to_string(s.next_job.fetch_add(1));
  {
    std::lock_guard lk(s.jobs_mu);
    job fresh;
    fresh.id = job_id;
    fresh.kind = identify ? "identify" : "analyze";
    s.jobs[job_id] = std::move(fresh);
    s.job_order.push_back(job_id);
    while (s.job_order.size() > daemon_state::max_kept_jobs) {
      s.jobs.erase(s.job_order.front());
      s.job_order.pop_front();
    }
  }
  s.metrics.gauge("llmaterial_jobs", "Jobs by state", {"state"}).with({"queued"}).inc();
  auto set_state = [&s, job_id, tags](const std::string& state, const std::string& stage, const json& result, const json& err) {
    json msg{{"job", job_id}, {"state", state}, {"stage", stage}};
    msg.update(tags);
    {
      std::lock_guard lk(s.jobs_mu);
      auto it = s.jobs.find(job_id);
      if (it != s.jobs.end()) {
        it->second.state = state;
        it->second.stage = stage;
        if (!result.is_null()) it->second.result = result;
        if (!err.is_null()) it->second.error = err;
      }
    }
    if (!err.is_null()) msg["error"] = err;
    const bool final = state == "done" || state == "failed";
    s.hub.broadcast("job", msg, final ? msg_priority::must_deliver : msg_priority::normal);
  };
  set_state("queued", "", nullptr, nullptr);
  auto work = [&s, tags, req = std::make_shared<measurement_request>(std::move(request)), identify, job_id, set_state, async, reply,
               receive_ms, parse_ms]() {
    const auto t0 = std::chrono::steady_clock::now();
    s.metrics.gauge("llmaterial_jobs", "Jobs by state", {"state"}).with({"queued"}).dec();
    s.metrics.gauge("llmaterial_jobs", "Jobs by state", {"state"}).with({"running"}).inc();
    auto finish = [&](http_reply r) {
      s.metrics.gauge("llmaterial_jobs", "Jobs by state", {"state"}).with({"running"}).dec();
      if (!async) reply(std::move(r));  // before the count drops: stop() waits for the count
      s.jobs_in_flight.fetch_sub(1);
    };
    auto fail_job = [&](const error& e) {
      const http_reply r = error_reply(e);
      set_state("failed", "", nullptr, json::parse(r.body)["error"]);
      finish(r);
    };
    try {
      set_state("running", "decode", nullptr, nullptr);
      auto cfg = pipeline::parse_config(req->cfg_text, req->cfg_name);
      if (!cfg) return fail_job(cfg.error());
      pipeline::analyze_options ao;
      ao.measure = req->measure;
      ao.background = req->background ? &*req->background : nullptr;
      ao.reference = req->reference ? &*req->reference : nullptr;
      ao.geometry = req->geometry;
      ao.maps = true;
      // The calibration: the one named, else the active one (none = uncalibrated, flagged).
      auto cal = s.on_db([&s, id = req->calibration_id]() -> pipeline::result<std::optional<calibration_record>> {
        std::optional<long long> use = id;
        if (!use) {
          auto a = s.history->active_calibration();
          if (!a) return tl::unexpected(from_store(a.error()));
          use = *a;
        }
        if (!use) return std::optional<calibration_record>{};
        auto c = s.history->get_calibration(*use);
        if (!c) return tl::unexpected(from_store(c.error()));
        return std::optional<calibration_record>(std::move(*c));
      });
      if (!cal) return fail_job(cal.error());
      if (*cal) {
        auto c = pipeline::calibration_from_json((*cal)->calibration, "calibration " + std::to_string((*cal)->id));
        if (!c) return fail_job({error_kind::internal, c.error(), ""});
        ao.calibration = std::move(*c);
        ao.calibration_name = "calibration " + std::to_string((*cal)->id) + " (" + (*cal)->name + ")";
        req->input_hashes["calibration"] = hash_of((*cal)->calibration.dump());
      }
      set_state("running", "dsp", nullptr, nullptr);
      auto a = pipeline::analyze(*cfg, req->capture, ao);
      if (!a) return fail_job(a.error());
      s.metrics.histogram("llmaterial_dsp_ms_per_frame", "DSP time per frame", {0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 25, 100})
          .with({})
          .observe(a->timings.dsp_ms / std::max<std::size_t>(1, a->capture.report.frames));
      json out = pipeline::analysis_to_json(*a);
      json params = {{"job", job_id}, {"parameters", out["parameters"]}, {"uncertainty", out["uncertainty"]}, {"flags", out["flags"]}};
      params.update(tags);
      s.hub.broadcast("parameters", params, msg_priority::normal);
      if (a->maps) {
        json maps = {{"job", job_id}, {"rd", pipeline::map_to_json(a->maps->rd)}, {"ra", pipeline::map_to_json(a->maps->ra)},
                     {"target", {{"range_m", a->em.range_m}, {"angle_deg", a->em.angle_deg}, {"velocity_mps", a->em.velocity_mps}}}};
        maps.update(tags);
        s.hub.broadcast("maps", maps, msg_priority::bulk);
      }
      json timings = pipeline::timings_to_json(a->timings);
      timings["receive"] = receive_ms;  // headers → whole body (includes waiting for a worker)
      timings["parse"] = parse_ms;      // multipart and the input hashes
      identification_record rec;
      rec.kind = identify ? "identify" : "analyze";
      if (identify) {
        set_state("running", "retrieval", nullptr, nullptr);
        pipeline::identify_options io;
        io.rag = req->rag;
        io.retrieval.k = req->top_k;
        // Retrieval on the database thread (the store has one owner); reasoning on this worker,
        // so a slow LLM never holds SQLite.
        const rag::measurement meas = pipeline::measurement_of(*a);
        auto retrieved = s.on_db([&s, &meas, io]() {
          pipeline::identify_options only_retrieve = io;
          auto r = pipeline::identify_measurement(meas, &*s.kb, only_retrieve, [](const rag::measurement&, std::span<const rag::hit>, bool) {
            return rag::identification{};
          });
          if (!r) r.error().where = "knowledge base";  // not the file's path
          return r;
        });
        if (!retrieved) return fail_job(retrieved.error());
        set_state("running", "reasoning", nullptr, nullptr);
        const auto r0 = std::chrono::steady_clock::now();
        if (s.settings.llm_backend == "builtin") {
          retrieved->id = s.reason(meas, retrieved->hits, io.rag);
        } else {
          // This job's own settings: options.model if given, and its tokens streamed to /ws.
          llm::llm_settings mine = s.settings.llm;
          if (!req->model.empty())
            for (auto& e : mine.endpoints) e.model = req->model;
          // Both hooks run on this worker thread, one pass after the other.
          auto pass = std::make_shared<std::string>("reasoning");
          mine.on_pass = [pass](std::string_view p) { *pass = p; };
          mine.on_token = [&s, job_id, pass](std::string_view channel, std::string_view text) {
            s.hub.broadcast("llm_token", {{"job", job_id}, {"pass", *pass}, {"channel", channel}, {"text", text}},
                            msg_priority::normal);
          };
          retrieved->id = llm::make_reasoner(mine)(meas, retrieved->hits, io.rag);
        }
        retrieved->reasoning_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - r0).count();
        if (!retrieved->id.warnings.empty())
          s.metrics.counter("llmaterial_llm_errors_total", "Identifications with LLM warnings (fallback, truncation)").with({}).inc();
        out["identification"] = pipeline::identification_to_json(*retrieved);
        timings["retrieval"] = retrieved->retrieval_ms;
        timings["reasoning"] = retrieved->reasoning_ms;
        rec.backend = retrieved->id.backend;
        rec.material = retrieved->id.material;
        rec.category = retrieved->id.category;
        rec.confidence = retrieved->id.confidence;
      }
      timings["total"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      set_state("running", "storing", nullptr, nullptr);
      out["job"] = job_id;
      for (auto it = tags.begin(); it != tags.end(); ++it) out[it.key()] = it.value();
      out["timings_ms"] = timings;
      out["input_hashes"] = req->input_hashes;
      rec.input_hashes = req->input_hashes;
      rec.result = out;
      rec.timings_ms = timings;
      auto stored = s.on_db([&s, &rec]() { return s.history->add_identification(rec); });
      if (!stored) return fail_job(from_store(stored.error()));
      out["id"] = *stored;
      json result_msg = {{"job", job_id}, {"id", *stored}, {"kind", rec.kind}, {"result", out}};
      result_msg.update(tags);
      s.hub.broadcast("result", result_msg, msg_priority::must_deliver);
      set_state("done", "", out, nullptr);
      finish(json_reply(200, out));
    } catch (const std::exception& e) {
      fail_job({error_kind::internal, e.what(), ""});
    }
  };
  if (async) reply(json_reply(202, {{"job", job_id}, {"state", "queued"}}));
  work();
}

}  // namespace llmaterial::daemon::detail
