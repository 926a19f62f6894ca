#include "llmaterial/server/identify.hpp"

#include <cstdlib>
#include <iomanip>
#include <sstream>

#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/server/files.hpp"
#include "llmaterial/server/kb_builtin.hpp"

namespace llmaterial::server {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

pipeline_error from_rag(const rag::error& e, const std::string& context = {}) {
  return pipeline_error{rag::to_string(e.kind), context.empty() ? e.message : context + ": " + e.message};
}

std::unique_ptr<rag::embedder> make_embedder(const kb_options& o, std::string& problem,
                                             std::vector<std::string>& warnings) {
  if (o.embedder == "builtin") return rag::make_builtin_embedder();
  if (!o.embed_endpoint) {
    problem = "embedder '" + o.embedder + "' needs an endpoint (URL and embedding model)";
    return nullptr;
  }
  if (o.embedder == "ollama") return make_ollama_embedder(*o.embed_endpoint);
  if (o.embedder == "openai") {
    llm_endpoint e = *o.embed_endpoint;
    if (e.model.empty()) {
      // The store records the embedding model's name, so it must be the server's real one.
      auto served = first_served_model(e);
      if (!served) {
        problem = "no embedding model given (--embed-model) and none found: " + served.error().message;
        return nullptr;
      }
      e.model = served->model;
      if (!served->warning.empty()) warnings.push_back(served->warning);
    }
    return make_openai_embedder(e);
  }
  problem = "unknown embedder '" + o.embedder + "' (builtin, ollama or openai)";
  return nullptr;
}

std::string fmt(double v, int prec = 3) {
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}

}  // namespace

fs::path default_kb_path() {
  // The server layer may read the environment; the libraries never do.
  if (const char* p = std::getenv("LLMATERIAL_KB"); p && *p) return p;
  if (const char* x = std::getenv("XDG_DATA_HOME"); x && *x) return fs::path(x) / "llmaterial" / "kb.sqlite";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".local" / "share" / "llmaterial" / "kb.sqlite";
  return fs::path("llmaterial-kb.sqlite");
}

pipeline_result<knowledge_base> open_knowledge_base(const kb_options& options) {
  const fs::path path = options.db.empty() ? default_kb_path() : options.db;
  if (path != ":memory:" && path.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    if (ec) return tl::unexpected(pipeline_error{"io", "cannot create " + path.parent_path().string() + ": " + ec.message()});
  }
  auto store = rag::knowledge_store::open(path.string());
  if (!store) return tl::unexpected(from_rag(store.error(), path.string()));
  std::string problem;
  std::vector<std::string> warnings;
  auto emb = make_embedder(options, problem, warnings);
  if (!emb) return tl::unexpected(pipeline_error{"invalid_argument", problem});
  knowledge_base kb{std::move(*store), std::move(emb), path, std::move(warnings)};
  if (options.builtin_docs) {
    for (const auto& d : builtin_documents()) {
      const auto* b = reinterpret_cast<const std::byte*>(d.text.data());
      auto r = kb.store.add_document({b, d.text.size()}, std::string(d.name), *kb.embedder, true);
      if (!r) {
        // A shipped document that does not load is a bug, but the user's own documents must stay usable.
        kb.warnings.push_back("built-in document " + std::string(d.name) + " not loaded: " + r.error().message);
      }
    }
  }
  return kb;
}

pipeline_result<rag::ingest_report> add_file(knowledge_base& kb, const fs::path& file) {
  auto bytes = read_file_bytes(file);
  if (!bytes) return tl::unexpected(pipeline_error{"io", bytes.error()});
  auto r = kb.store.add_document(*bytes, file.filename().string(), *kb.embedder);
  if (!r) return tl::unexpected(from_rag(r.error(), file.string()));
  return std::move(*r);
}

pipeline_result<identify_result> identify_analysis(knowledge_base* kb, const json& analysis_json,
                                                   const identify_request& req) {
  identify_result out;
  const rag::measurement m = rag::measurement_from_analysis_json(analysis_json);
  out.query = rag::build_query(m);
  if (req.rag) {
    if (!kb) return tl::unexpected(pipeline_error{"internal", "identify with RAG needs a knowledge base"});
    auto hits = rag::hybrid_search(kb->store, *kb->embedder, out.query, rag::reflection_target_of(m), req.kb.retrieval);
    if (!hits) return tl::unexpected(from_rag(hits.error(), "knowledge base " + kb->path.string()));
    out.hits = std::move(*hits);
  }
  const llm_settings* settings = req.llm == "builtin" ? nullptr : &req.llm_config;
  out.id = identify_with_fallback(settings, m, out.hits, req.rag);
  if (kb) out.id.warnings.insert(out.id.warnings.end(), kb->warnings.begin(), kb->warnings.end());
  out.json = analysis_json;
  out.json["identification"] = rag::to_json(out.id);
  out.json["identification"]["query"] = out.query;
  // What reached the reasoner and from which list: the evidence trail behind the citations.
  json retrieved = json::array();
  for (const auto& h : out.hits) {
    json r = {{"chunk_id", h.chunk.id}, {"document", h.chunk.document}, {"score", h.score}};
    r["page"] = h.chunk.page_start;
    if (h.bm25_rank) r["bm25_rank"] = *h.bm25_rank;
    if (h.vector_rank) r["vector_rank"] = *h.vector_rank;
    if (h.fact_rank) {
      r["fact_rank"] = *h.fact_rank;
      r["fact_material"] = h.fact_material;
    }
    retrieved.push_back(std::move(r));
  }
  out.json["identification"]["retrieved"] = std::move(retrieved);
  return out;
}

pipeline_result<identify_result> identify_with(knowledge_base* kb, const identify_request& req) {
  auto a = analyze(req);
  if (!a) return tl::unexpected(a.error());
  auto r = identify_analysis(kb, a->json, req);
  if (r) r->measured = std::move(*a);
  return r;
}

pipeline_result<identify_result> identify(const identify_request& req) {
  if (!req.rag) return identify_with(nullptr, req);
  auto kb = open_knowledge_base(req.kb);
  if (!kb) return tl::unexpected(kb.error());
  return identify_with(&*kb, req);
}

std::string format_identification(const identify_result& r) {
  const auto& id = r.id;
  std::ostringstream os;
  os << "identification: " << id.material << " (" << id.category << "), confidence " << fmt(id.confidence, 2)
     << " — backend " << id.backend << (id.model ? " " + *id.model : "") << (id.rag ? ", with RAG" : ", without RAG") << "\n";
  if (!id.candidates.empty()) {
    os << "candidates:";
    for (std::size_t i = 0; i < id.candidates.size() && i < 5; ++i) {
      os << (i ? "," : "") << " " << id.candidates[i].material << " (" << id.candidates[i].category << ") "
         << fmt(id.candidates[i].score, 2);
    }
    os << "\n";
  }
  for (const auto& s : id.reasoning) os << "  " << s << "\n";
  for (const auto& c : id.citations) {
    os << "  [chunk " << c.chunk_id << "] " << c.document;
    if (c.page) os << " p." << *c.page;
    os << "\n";
  }
  for (const auto& w : id.warnings) os << "warning: " << w << "\n";
  return os.str();
}

}  // namespace llmaterial::server
