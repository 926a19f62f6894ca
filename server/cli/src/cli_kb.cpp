// `identify` helpers, `kb …` and `eval` subcommands of the CLI.
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include "llmaterial/server/cli_commands.hpp"
#include "llmaterial/server/files.hpp"
#include "llmaterial/server/json_shapes.hpp"

namespace llmaterial::server {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string shorten(std::string s, std::size_t n) {
  for (auto& c : s)
    if (c == '\n') c = ' ';
  if (s.size() > n) s = s.substr(0, n - 3) + "...";
  return s;
}

// Left-aligns to `width` display columns, counting UTF-8 code points (✓ is one column, three bytes).
std::string pad(const std::string& s, std::size_t width) {
  std::size_t cols = 0;
  for (unsigned char c : s)
    if ((c & 0xC0) != 0x80) ++cols;
  return cols >= width ? s + " " : s + std::string(width - cols, ' ');
}

}  // namespace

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
  auto text = read_text_file(*path);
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
    auto s = llm_settings_from_json(llm, "llm");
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
  cmd->add_option("--kb", o.db, "knowledge-base SQLite file (default $LLMATERIAL_KB or ~/.local/share/llmaterial/kb.sqlite)");
  cmd->add_option("--embedder", o.embedder, "builtin (default, no download), ollama or openai")
      ->check(CLI::IsMember({"builtin", "ollama", "openai"}));
  cmd->add_option("--embed-model", o.embed_model, "embedding model for ollama/openai embedders (e.g. nomic-embed-text)");
  cmd->add_option("--top-k", o.top_k, "retrieved chunks given to the reasoner")->capture_default_str()->check(CLI::Range(1, 50));
  cmd->add_flag("--no-builtin-docs", o.no_builtin_docs, "do not load the shipped kb_docs");
}

llm_settings to_llm_settings(const llm_cli& o) {
  llm_settings s;
  if (o.llm == "builtin") return s;
  // The config's endpoints of the chosen kind (a pool), unless the command line names an endpoint.
  if (o.config_settings && !o.endpoint_given) {
    s = *o.config_settings;
    std::erase_if(s.endpoints, [&](const llm_endpoint& e) { return e.kind != o.llm; });
    if (!s.endpoints.empty()) return s;
  }
  llm_endpoint e;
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
    llm_endpoint e;
    e.kind = kb.embedder;
    e.base_url = kb.embedder == "ollama" ? endpoints.ollama_url : endpoints.openai_url;
    e.model = kb.embed_model.empty() ? (kb.embedder == "ollama" ? "nomic-embed-text" : "") : kb.embed_model;
    e.api_key = endpoints.api_key;
    o.embed_endpoint = e;
  }
  return o;
}

std::vector<CLI::App*> add_kb_commands(CLI::App* kb, kb_command_cli& o) {
  kb->require_subcommand(1);
  auto* add = kb->add_subcommand("add", "add PDF, Markdown or text files (re-adding an unchanged file is a no-op)");
  add->add_option("FILES", o.files, "files to add")->required();
  auto* list = kb->add_subcommand("list", "list the documents");
  auto* remove = kb->add_subcommand("remove", "remove a document by id or name");
  remove->add_option("DOCUMENT", o.remove, "document id or name")->required();
  auto* search = kb->add_subcommand("search", "hybrid (BM25 + vector, + fact index with --fresnel) search");
  search->add_option("QUERY", o.query, "search text")->required();
  search->add_option("--fresnel", o.fresnel, "a measured Fresnel coefficient: also rank chunks whose stated facts predict it")
      ->check(CLI::Range(0.0, 1.0));
  search->add_option("--fresnel-sigma", o.fresnel_sigma, "its 1-sigma uncertainty")->capture_default_str()->check(CLI::Range(1e-4, 1.0));
  auto* reindex = kb->add_subcommand("reindex", "re-embed every chunk with the current embedder");
  for (auto* c : {add, list, remove, search, reindex}) {
    add_kb_options(c, o.kb);
    c->add_option("--ollama-url", o.endpoints.ollama_url, "Ollama server (for --embedder ollama)");
    c->add_option("--openai-url", o.endpoints.openai_url, "OpenAI-compatible server (for --embedder openai)");
    c->add_flag("--json", o.json, "JSON output");
  }
  return {add, list, remove, search, reindex};
}

int run_kb(const std::vector<CLI::App*>& cmds, const kb_command_cli& o) {
  auto kb = open_knowledge_base(to_kb_options(o.kb, o.endpoints));
  if (!kb) return fail_with(kb.error());
  for (const auto& w : kb->warnings) std::cerr << "warning: " << w << "\n";
  if (*cmds[0]) {  // add
    int failures = 0;
    json out = json::array();
    for (const auto& f : o.files) {
      auto r = add_file(*kb, f);
      if (!r) {
        // One bad file must not lose the others: report it and go on.
        fail_line(r.error().message);
        ++failures;
        continue;
      }
      const char* what = r->result == rag::ingest_report::outcome::added      ? "added"
                         : r->result == rag::ingest_report::outcome::replaced ? "replaced"
                                                                              : "unchanged";
      if (o.json) {
        out.push_back({{"id", r->document.id}, {"name", r->document.name}, {"result", what}, {"pages", r->document.pages},
                       {"chunks", r->document.chunks}, {"warnings", r->warnings}});
      } else {
        std::cout << what << ": " << r->document.name << " (id " << r->document.id << ", " << r->document.pages << " pages, "
                  << r->document.chunks << " chunks)\n";
        for (const auto& w : r->warnings) std::cout << "  warning: " << w << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return failures ? 2 : 0;
  }
  if (*cmds[1]) {  // list
    auto docs = kb->store.list_documents();
    if (!docs) return fail_line(docs.error().message);
    json out = json::array();
    for (const auto& d : *docs) {
      if (o.json) {
        out.push_back({{"id", d.id}, {"name", d.name}, {"title", d.title}, {"format", d.format}, {"pages", d.pages},
                       {"chunks", d.chunks}, {"builtin", d.builtin}, {"added_utc", d.added_utc}});
      } else {
        std::cout << std::setw(4) << d.id << "  " << std::left << std::setw(36) << d.name << std::right << std::setw(4)
                  << d.chunks << " chunks  " << (d.builtin ? "built-in" : d.format) << "  " << d.title << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return 0;
  }
  if (*cmds[2]) {  // remove
    long long id = 0;
    bool numeric = !o.remove.empty() && o.remove.find_first_not_of("0123456789") == std::string::npos;
    if (numeric) {
      id = std::stoll(o.remove);
    } else {
      auto d = kb->store.find_document(o.remove);
      if (!d) return fail_line(d.error().message);
      if (!*d) return fail_line("no document named '" + o.remove + "' in " + kb->path.string() + " (see llmaterial kb list)");
      id = (*d)->id;
    }
    auto r = kb->store.remove_document(id);
    if (!r) return fail_line(r.error().message);
    std::cout << "removed document " << id << "\n";
    return 0;
  }
  if (*cmds[3]) {  // search
    rag::retrieval_options ro;
    ro.k = o.kb.top_k;
    std::optional<rag::reflection_target> target;
    if (o.fresnel >= 0) target = rag::reflection_target{o.fresnel, o.fresnel_sigma, o.fresnel_sigma};
    auto hits = rag::hybrid_search(kb->store, *kb->embedder, o.query, target, ro);
    if (!hits) return fail_line(hits.error().message);
    json out = json::array();
    for (const auto& h : *hits) {
      if (o.json) {
        out.push_back({{"chunk_id", h.chunk.id}, {"document", h.chunk.document}, {"page", h.chunk.page_start},
                       {"score", h.score}, {"bm25_rank", h.bm25_rank ? json(*h.bm25_rank) : json(nullptr)},
                       {"vector_rank", h.vector_rank ? json(*h.vector_rank) : json(nullptr)},
                       {"fact_rank", h.fact_rank ? json(*h.fact_rank) : json(nullptr)},
                       {"fact_material", h.fact_rank ? json(h.fact_material) : json(nullptr)}, {"text", h.chunk.text}});
      } else {
        std::cout << "[chunk " << h.chunk.id << "] " << h.chunk.document << " p." << h.chunk.page_start << "  score "
                  << std::setprecision(3) << h.score;
        if (h.fact_rank) std::cout << "  (fact #" << *h.fact_rank << ": " << h.fact_material << ")";
        std::cout << "\n    " << shorten(h.chunk.text, 160) << "\n";
      }
    }
    if (o.json) std::cout << out.dump(2) << "\n";
    return 0;
  }
  if (*cmds[4]) {  // reindex
    auto n = kb->store.reindex(*kb->embedder);
    if (!n) return fail_line(n.error().message);
    std::cout << "re-embedded " << *n << " chunks with " << kb->embedder->model() << "\n";
    return 0;
  }
  return 0;
}

void add_eval_options(CLI::App* cmd, eval_cli& o) {
  cmd->add_option("DATASET_DIR", o.dataset, "a dataset written by `llmaterial simulate` (dataset.json inside)")->required();
  cmd->add_flag("--no-rag", o.no_rag, "only the ablation without the knowledge base");
  cmd->add_flag("--json", o.json, "JSON output");
  add_llm_options(cmd, o.llm);
  add_kb_options(cmd, o.kb);
}

int run_eval(const eval_cli& options) {
  eval_cli o = options;
  if (auto c = load_llm_config(o.llm); !c) return fail_line(c.error());
  const fs::path dir = o.dataset;
  auto text = read_text_file(dir / "dataset.json");
  if (!text) return fail_line(text.error());
  json manifest = json::parse(*text, nullptr, false);
  if (manifest.is_discarded() || manifest.value("kind", "") != "llmaterial.dataset" || !manifest.contains("captures")) {
    return fail_line((dir / "dataset.json").string() + ": not an LLMaterial dataset manifest (write one with llmaterial simulate)");
  }
  const fs::path cfg = dir / manifest.value("radar_cfg", "radar.cfg");
  std::optional<fs::path> background;
  if (manifest.contains("background") && manifest["background"].is_string()) background = dir / manifest["background"].get<std::string>();
  layout_request layout;
  if (manifest.contains("layout") && manifest["layout"].is_object()) {
    layout.lanes = lane_layout_from_string(manifest["layout"].value("lanes", "raw"));
    layout.iq = iq_order_from_string(manifest["layout"].value("iq", ""));
  }

  // Calibrate once with the dataset's sphere (conventions.md: K from a metal sphere).
  std::optional<fs::path> cal_path;
  if (manifest.contains("calibration") && manifest["calibration"].is_object()) {
    capture_request cr;
    cr.capture = dir / manifest["calibration"].value("capture", "calibration/sphere.bin");
    cr.cfg = cfg;
    cr.background = background;
    cr.layout = layout;
    auto cal = calibrate(cr, manifest["calibration"].value("sphere_diameter_m", 0.063));
    if (!cal) return fail_line("calibration: " + cal.error().message);
    cal_path = fs::temp_directory_path() / ("llmaterial-eval-cal-" + std::to_string(::getpid()) + ".json");
    if (auto s = save_calibration(*cal, *cal_path); !s) return fail_with(s.error());
  }

  std::optional<knowledge_base> kb;
  if (!o.no_rag) {
    auto k = open_knowledge_base(to_kb_options(o.kb, o.llm));
    if (!k) return fail_with(k.error());
    kb = std::move(*k);
  }

  struct row {
    std::string name, truth_material, truth_category;
    std::optional<rag::identification> with_rag, without_rag;
    std::string error;
  };
  std::vector<row> rows;
  for (const auto& c : manifest["captures"]) {
    row r;
    r.name = c.value("name", "?");
    r.truth_material = c.value("material", "?");
    r.truth_category = c.value("category", "unknown");
    identify_request req;
    req.capture = dir / c.value("capture", "");
    req.cfg = cfg;
    req.background = background;
    req.layout = layout;
    if (cal_path) req.calibration = *cal_path;
    if (c.contains("geometry") && c["geometry"].is_string() && !c["geometry"].get<std::string>().empty()) {
      auto g = geometry_from_text_or_file((dir / c["geometry"].get<std::string>()).string());
      if (!g) return fail_line(g.error());
      req.geometry = *g;
    }
    req.llm = o.llm.llm;
    req.llm_config = to_llm_settings(o.llm);
    req.kb = to_kb_options(o.kb, o.llm);
    auto a = analyze(req);
    if (!a) {
      r.error = a.error().message;
      rows.push_back(std::move(r));
      continue;
    }
    req.rag = false;
    auto without = identify_analysis(nullptr, a->json, req);
    if (without) r.without_rag = without->id;
    if (kb) {
      req.rag = true;
      auto with = identify_analysis(&*kb, a->json, req);
      if (with) r.with_rag = with->id;
      else r.error = with.error().message;
    }
    rows.push_back(std::move(r));
  }
  if (cal_path) {
    std::error_code ec;
    fs::remove(*cal_path, ec);
  }

  auto correct = [](const row& r, const std::optional<rag::identification>& id) {
    return id && id->category == r.truth_category;
  };
  int n = 0, ok_rag = 0, ok_plain = 0;
  std::map<std::string, std::map<std::string, int>> conf_rag, conf_plain;
  for (const auto& r : rows) {
    ++n;
    if (correct(r, r.with_rag)) ++ok_rag;
    if (correct(r, r.without_rag)) ++ok_plain;
    if (r.with_rag) ++conf_rag[r.truth_category][r.with_rag->category];
    if (r.without_rag) ++conf_plain[r.truth_category][r.without_rag->category];
  }

  if (o.json) {
    json out{{"dataset", dir.string()}, {"objects", n}, {"backend", o.llm.llm}};
    json items = json::array();
    for (const auto& r : rows) {
      json it{{"name", r.name}, {"truth", {{"material", r.truth_material}, {"category", r.truth_category}}}};
      if (r.without_rag) it["without_rag"] = {{"material", r.without_rag->material}, {"category", r.without_rag->category},
                                              {"confidence", r.without_rag->confidence}, {"correct", correct(r, r.without_rag)}};
      if (r.with_rag) it["with_rag"] = {{"material", r.with_rag->material}, {"category", r.with_rag->category},
                                        {"confidence", r.with_rag->confidence}, {"correct", correct(r, r.with_rag)}};
      if (!r.error.empty()) it["error"] = r.error;
      items.push_back(it);
    }
    out["items"] = items;
    out["accuracy"] = {{"without_rag", n ? static_cast<double>(ok_plain) / n : 0.0}};
    if (!o.no_rag) out["accuracy"]["with_rag"] = n ? static_cast<double>(ok_rag) / n : 0.0;
    out["confusion"] = {{"without_rag", conf_plain}};
    if (!o.no_rag) out["confusion"]["with_rag"] = conf_rag;
    std::cout << out.dump(2) << "\n";
    return 0;
  }

  std::cout << "Ablation on " << dir.string() << " (" << n << " objects, reasoner " << o.llm.llm << "; correct = category)\n\n";
  std::cout << pad("object", 16) << pad("truth", 28) << pad("without RAG", 34);
  if (!o.no_rag) std::cout << "with RAG";
  std::cout << "\n";
  auto cell = [&](const row& r, const std::optional<rag::identification>& id) {
    if (!id) return std::string("error");
    return std::string(correct(r, id) ? "✓ " : "✗ ") + id->material + " (" + id->category + ")";
  };
  for (const auto& r : rows) {
    std::cout << pad(r.name, 16) << pad(r.truth_material + " (" + r.truth_category + ")", 28) << pad(cell(r, r.without_rag), 34);
    if (!o.no_rag) std::cout << cell(r, r.with_rag);
    std::cout << "\n";
    if (!r.error.empty()) std::cout << "    error: " << r.error << "\n";
  }
  std::cout << "\naccuracy without RAG: " << ok_plain << "/" << n;
  if (!o.no_rag) std::cout << "   with RAG: " << ok_rag << "/" << n;
  std::cout << "\n";
  auto print_conf = [&](const char* title, const std::map<std::string, std::map<std::string, int>>& m) {
    std::set<std::string> cols;
    for (const auto& [t, row_map] : m)
      for (const auto& [p, k] : row_map) cols.insert(p);
    std::cout << "\nconfusion " << title << " (rows truth, columns predicted)\n" << std::setw(12) << "";
    for (const auto& c : cols) std::cout << std::setw(11) << c;
    std::cout << "\n";
    for (const auto& [t, row_map] : m) {
      std::cout << std::setw(12) << t;
      for (const auto& c : cols) {
        auto it = row_map.find(c);
        std::cout << std::setw(11) << (it == row_map.end() ? 0 : it->second);
      }
      std::cout << "\n";
    }
  };
  print_conf("without RAG", conf_plain);
  if (!o.no_rag) print_conf("with RAG", conf_rag);
  return 0;
}

}  // namespace llmaterial::server
