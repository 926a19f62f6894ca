// Option groups and helpers the subcommands share: errors and exit codes, capture, LLM and
// knowledge-base options.
#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdlib>

#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;
using pipeline::error_kind;

int fail_line(const std::string& message, int code) {
  std::cerr << "llmaterial: error: " << message << "\n";
  return code;
}

int exit_code(error_kind kind) noexcept {
  switch (kind) {
    case error_kind::internal: return 1;
    case error_kind::no_target: return 3;
    case error_kind::device: return 4;
    default: return 2;
  }
}

int fail_with(const pipeline::error& e) { return fail_line(e.text(), exit_code(e.kind)); }

CLI::Validator finite_number(double lo, double hi) {
  std::ostringstream desc;
  desc << "FINITE in [" << lo << ", " << hi << "]";
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (text.empty() || !end || *end != '\0' || !std::isfinite(v) || v < lo || v > hi) {
          std::ostringstream os;
          os << "must be a finite number in [" << lo << ", " << hi << "] (got '" << text.substr(0, 40) << "')";
          return os.str();
        }
        return {};
      },
      desc.str());
}

CLI::Validator non_empty() {
  return CLI::Validator([](std::string& text) -> std::string { return text.empty() ? "must not be empty" : ""; }, "NONEMPTY");
}

std::string fmt(double v, int prec) {
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}


void add_capture_options(CLI::App* cmd, capture_cli& o, bool with_capture_arg) {
  if (with_capture_arg) cmd->add_option("CAPTURE", o.capture, "DCA1000 capture (.bin; X_Raw_0.bin pulls in X_Raw_1.bin, ...)")->required();
  cmd->add_option("--cfg", o.cfg, "TI mmWave SDK radar .cfg the capture was recorded with")->required();
  cmd->add_option("--background", o.background, "empty-scene capture, subtracted from every chirp (complex)");
  cmd->add_option("--layout", o.layout, "byte layout: raw (DCA1000 lanes, Studio), delaned (DCA1000EVM_CLI reorder) or auto (self-check)")
      ->check(CLI::IsMember({"raw", "delaned", "auto"}));
  cmd->add_option("--iq", o.iq, "I/Q order (default from adcbufCfg SampleSwap)")->check(CLI::IsMember({"i-first", "q-first"}));
  cmd->add_option("--lanes", o.lanes, "LVDS lanes: 2 (xWR16xx/18xx/68xx) or 4 (xWR12xx/14xx)")->check(CLI::IsMember({2, 4}));
  auto* range = cmd->add_option("--target-range-m", o.hint_range_m, "look for the target near this range (m)")->check(finite_number(1e-3, 1000));
  cmd->add_option("--target-angle-deg", o.hint_angle_deg, "... and this azimuth (deg, positive toward +x)")->check(finite_number(-90, 90))->needs(range);
  cmd->add_option("--min-range-m", o.min_range_m, "search window: nearest range (m)")->capture_default_str()->check(finite_number(0, 1000));
  cmd->add_option("--max-range-m", o.max_range_m, "search window: farthest range (m)")->capture_default_str()->check(finite_number(0, 1000));
  cmd->add_option("--max-angle-deg", o.max_angle_deg, "search window: |azimuth| limit (deg)")->capture_default_str()->check(finite_number(0.1, 90));
  cmd->add_option("--doa", o.doa, "angle estimator: capon or bartlett")->check(CLI::IsMember({"capon", "bartlett"}))->capture_default_str();
}

pipeline::result<pipeline::measure_options> to_measure_options(const capture_cli& o) {
  pipeline::measure_options r;
  if (o.layout == "auto") r.layout.auto_detect = true;
  else if (!o.layout.empty()) r.layout.lanes = pipeline::lane_layout_from_string(o.layout);
  if (!o.iq.empty()) r.layout.iq = pipeline::iq_order_from_string(o.iq);
  if (o.lanes) r.layout.num_lanes = o.lanes;
  if (o.hint_range_m != 0) {
    if (!(o.hint_range_m > 0)) return pipeline::fail(error_kind::invalid_argument, "--target-range-m must be positive");
    dsp::target_hint h;
    h.range_m = o.hint_range_m;
    if (o.hint_angle_deg != 1e9) h.angle_deg = o.hint_angle_deg;
    r.hint = h;
  }
  if (!(o.min_range_m >= 0) || !(o.max_range_m > o.min_range_m)) {
    return pipeline::fail(error_kind::invalid_argument, "the search window needs 0 <= --min-range-m < --max-range-m");
  }
  r.window.min_range_m = o.min_range_m;
  r.window.max_range_m = o.max_range_m;
  r.window.min_angle_deg = -o.max_angle_deg;
  r.window.max_angle_deg = o.max_angle_deg;
  r.processing.measure.angle_method = o.doa == "bartlett" ? dsp::doa_method::bartlett : dsp::doa_method::capon;
  return r;
}

pipeline::result<loaded_inputs> load_inputs(const capture_cli& o) {
  loaded_inputs in;
  auto cfg = pipeline::read_config(o.cfg);
  if (!cfg) return tl::unexpected(cfg.error());
  in.cfg = std::move(*cfg);
  auto cap = pipeline::read_capture(o.capture);
  if (!cap) return tl::unexpected(cap.error());
  in.capture = std::move(*cap);
  if (!o.background.empty()) {
    auto bg = pipeline::read_capture(o.background);
    if (!bg) return tl::unexpected(bg.error());
    in.background = std::move(*bg);
  }
  return in;
}

pipeline::result<pipeline::knowledge_base> open_kb(const kb_options& o) {
  std::vector<std::string> warnings;
  auto emb = llm::make_embedder(o.embedder, o.embed_endpoint, &warnings);
  if (!emb) return tl::unexpected(emb.error());
  auto kb = pipeline::open_knowledge_base(o.db, std::move(*emb), o.builtin_docs);
  if (kb) kb->warnings.insert(kb->warnings.end(), warnings.begin(), warnings.end());
  return kb;
}

void add_llm_options(CLI::App* cmd, llm_cli& o) {
  cmd->add_option("--llm", o.llm, "reasoner: builtin (offline, default), ollama or openai (OpenAI-compatible: llama.cpp, vLLM, LM Studio)")
      ->check(CLI::IsMember({"builtin", "ollama", "openai"}))
      ->capture_default_str()
      ->each([&o](const std::string&) { o.llm_given = true; });
  cmd->add_option("--llm-config", o.config,
                  "JSON config with the LLM backend and endpoints (default $LLMATERIAL_CONFIG or ~/.config/llmaterial/config.json)");
  auto endpoint = [&o](const std::string&) { o.endpoint_given = true; };
  cmd->add_option("--ollama-url", o.ollama_url, "Ollama server")->capture_default_str()->each(endpoint);
  cmd->add_option("--openai-url", o.openai_url, "OpenAI-compatible server (without /v1)")->capture_default_str()->each(endpoint);
  cmd->add_option("--model", o.model, "model name (default deepseek-r1:14b for Ollama; for OpenAI-compatible servers the first one GET /v1/models lists)")
      ->each(endpoint);
  cmd->add_option("--api-key", o.api_key, "API key for the OpenAI-compatible server (default $OPENAI_API_KEY)")->each(endpoint);
  cmd->add_option("--first-token-timeout-s", o.first_token_timeout_s, "give up when no token arrives for this long")->capture_default_str();
  cmd->add_option("--total-timeout-s", o.total_timeout_s, "give up on one answer after this long")->capture_default_str();
}

std::optional<fs::path> default_config_path() {
  if (const char* p = std::getenv("LLMATERIAL_CONFIG"); p && *p) return fs::path(p);
  fs::path candidate;
  if (const char* x = std::getenv("XDG_CONFIG_HOME"); x && *x) candidate = fs::path(x) / "llmaterial" / "config.json";
  else if (const char* h = std::getenv("HOME"); h && *h) candidate = fs::path(h) / ".config" / "llmaterial" / "config.json";
  std::error_code ec;
  if (!candidate.empty() && fs::exists(candidate, ec)) return candidate;
  return std::nullopt;
}

tl::expected<void, std::string> load_llm_config(llm_cli& o) {
  std::optional<fs::path> path;
  if (!o.config.empty()) path = fs::path(o.config);
  else path = default_config_path();
  if (!path) return {};
  auto text = pipeline::read_text_file(*path);
  if (!text) return tl::unexpected(text.error());
  const json j = json::parse(*text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return tl::unexpected(path->string() + ": not a JSON object");
  for (const auto& [k, v] : j.items())
    if (k != "llm") return tl::unexpected(path->string() + ": unknown key '" + k + "' (the config has one key, \"llm\")");
  if (!j.contains("llm")) return {};
  json llm = j["llm"];
  if (!llm.is_object()) return tl::unexpected(path->string() + ": \"llm\" must be an object");
  std::string backend;
  if (llm.contains("backend")) {
    if (!llm["backend"].is_string()) return tl::unexpected(path->string() + ": llm.backend must be builtin, ollama or openai");
    backend = llm["backend"].get<std::string>();
    if (backend != "builtin" && backend != "ollama" && backend != "openai")
      return tl::unexpected(path->string() + ": llm.backend '" + backend + "' is not builtin, ollama or openai");
    llm.erase("backend");
  }
  if (!llm.empty()) {
    auto s = llm::llm_settings_from_json(llm, "llm");
    if (!s) return tl::unexpected(path->string() + ": " + s.error());
    o.config_settings = std::move(*s);
  }
  // The backend: --llm, else the config's "backend", else the kind of its first endpoint.
  if (!o.llm_given) {
    if (!backend.empty()) o.llm = backend;
    else if (o.config_settings && !o.config_settings->endpoints.empty()) o.llm = o.config_settings->endpoints.front().kind;
  }
  return {};
}

void add_kb_options(CLI::App* cmd, kb_cli& o) {
  cmd->add_option("--kb", o.db, "knowledge-base SQLite file (default $LLMATERIAL_KB or ~/.local/share/llmaterial/kb.sqlite)")->check(non_empty());
  cmd->add_option("--embedder", o.embedder, "builtin (default, no download), ollama or openai")
      ->check(CLI::IsMember({"builtin", "ollama", "openai"}));
  cmd->add_option("--embed-model", o.embed_model, "embedding model for ollama/openai embedders (e.g. nomic-embed-text)");
  cmd->add_option("--top-k", o.top_k, "retrieved chunks given to the reasoner")->capture_default_str()->check(CLI::Range(1, 50));
  cmd->add_flag("--no-builtin-docs", o.no_builtin_docs, "do not load the shipped kb_docs");
}

llm::llm_settings to_llm_settings(const llm_cli& o) {
  llm::llm_settings s;
  if (o.llm == "builtin") return s;
  // The config's endpoints of the chosen kind (a pool), unless the command line names an endpoint.
  if (o.config_settings && !o.endpoint_given) {
    s = *o.config_settings;
    std::erase_if(s.endpoints, [&](const llm::llm_endpoint& e) { return e.kind != o.llm; });
    if (!s.endpoints.empty()) return s;
  }
  llm::llm_endpoint e;
  e.kind = o.llm;
  e.base_url = o.llm == "ollama" ? o.ollama_url : o.openai_url;
  // OpenAI-compatible without --model: the first model the server lists (llm_identify asks it).
  e.model = !o.model.empty() ? o.model : (o.llm == "ollama" ? "deepseek-r1:14b" : "");
  e.api_key = o.api_key;
  if (e.api_key.empty()) {
    if (const char* k = std::getenv("OPENAI_API_KEY"); k) e.api_key = k;
  }
  e.first_token_timeout_s = o.first_token_timeout_s;
  e.total_timeout_s = o.total_timeout_s;
  s.endpoints.push_back(e);
  return s;
}

kb_options to_kb_options(const kb_cli& kb, const llm_cli& endpoints) {
  kb_options o;
  if (!kb.db.empty()) o.db = kb.db;
  o.builtin_docs = !kb.no_builtin_docs;
  o.embedder = kb.embedder;
  o.retrieval.k = kb.top_k;
  if (kb.embedder != "builtin") {
    llm::llm_endpoint e;
    e.kind = kb.embedder;
    e.base_url = kb.embedder == "ollama" ? endpoints.ollama_url : endpoints.openai_url;
    e.model = kb.embed_model.empty() ? (kb.embedder == "ollama" ? "nomic-embed-text" : "") : kb.embed_model;
    e.api_key = endpoints.api_key;
    o.embed_endpoint = e;
  }
  return o;
}

}  // namespace llmaterial::cli
