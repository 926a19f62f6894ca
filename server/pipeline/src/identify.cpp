#include "llmaterial/pipeline/identify.hpp"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <iomanip>
#include <sstream>

#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/kb_builtin.hpp"

namespace llmaterial::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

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

result<knowledge_base> open_knowledge_base(const fs::path& path_in, std::unique_ptr<rag::embedder> embedder,
                                           bool builtin_docs) {
  const fs::path path = path_in.empty() ? default_kb_path() : path_in;
  if (!embedder) return fail(error_kind::internal, "open_knowledge_base needs an embedder");
  if (path != ":memory:" && path.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    if (ec) return fail(error_kind::io, "cannot create " + path.parent_path().string() + ": " + ec.message());
  }
  auto store = rag::knowledge_store::open(path.string());
  if (!store) return tl::unexpected(from_rag(store.error(), path.string()));
  knowledge_base kb{std::move(*store), std::move(embedder), path, {}};
  if (builtin_docs) {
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

result<rag::ingest_report> add_document(knowledge_base& kb, std::span<const std::byte> bytes, const std::string& name,
                                        const rag::ingest_progress& progress) {
  auto r = kb.store.add_document(bytes, name, *kb.embedder, false, {}, progress);
  if (!r) return tl::unexpected(from_rag(r.error(), name));
  return std::move(*r);
}

reasoner builtin_reasoner() {
  return [](const rag::measurement& m, std::span<const rag::hit> hits, bool rag) {
    return rag::builtin_identify(m, hits, rag);
  };
}

rag::measurement measurement_of(const analysis& a) {
  // Through the contract JSON on purpose: the reasoner then sees exactly what `analyze --json`
  // prints, so an analysis stored or posted as JSON is reasoned on identically (one mapping).
  return rag::measurement_from_analysis_json(analysis_to_json(a));
}

result<identification_result> identify_measurement(const rag::measurement& m, knowledge_base* kb,
                                                   const identify_options& options, const reasoner& reason) {
  identification_result out;
  out.query = rag::build_query(m);
  auto t0 = std::chrono::steady_clock::now();
  if (options.rag) {
    if (!kb) return fail(error_kind::internal, "identify with RAG needs a knowledge base");
    auto hits = rag::hybrid_search(kb->store, *kb->embedder, out.query, rag::reflection_target_of(m), options.retrieval);
    if (!hits) return tl::unexpected(from_rag(hits.error(), "knowledge base " + kb->path.string()));
    out.hits = std::move(*hits);
  }
  auto t1 = std::chrono::steady_clock::now();
  out.retrieval_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  out.id = reason ? reason(m, out.hits, options.rag) : rag::builtin_identify(m, out.hits, options.rag);
  out.reasoning_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count();
  if (kb) out.id.warnings.insert(out.id.warnings.end(), kb->warnings.begin(), kb->warnings.end());
  return out;
}

result<identification_result> identify(const analysis& a, knowledge_base* kb, const identify_options& options,
                                       const reasoner& reason) {
  return identify_measurement(measurement_of(a), kb, options, reason);
}

json identification_to_json(const identification_result& r) {
  json j = rag::to_json(r.id);
  j["query"] = r.query;
  // What reached the reasoner and from which list: the evidence trail behind the citations.
  json retrieved = json::array();
  for (const auto& h : r.hits) retrieved.push_back(hit_to_json(h, false));
  j["retrieved"] = std::move(retrieved);
  return j;
}

json chunk_to_json(const rag::stored_chunk& c) {
  json pages = json::array();
  for (const auto& m : c.page_marks) pages.push_back({{"offset", m.offset}, {"page", m.page}});
  return {{"chunk_id", c.id},     {"document", c.document}, {"page_start", c.page_start}, {"page_end", c.page_end},
          {"heading", c.heading_path}, {"paged", c.paged},  {"pages", std::move(pages)},  {"text", c.text}};
}

json hit_to_json(const rag::hit& h, bool with_text) {
  const auto opt = [](const std::optional<int>& v) { return v ? json(*v) : json(nullptr); };
  json e = {{"document", h.chunk.document},
            {"chunk_id", h.chunk.id},
            {"page", h.chunk.paged ? json(h.passage.page) : json(nullptr)},
            {"page_start", h.chunk.page_start},
            {"page_end", h.chunk.page_end},
            {"heading", h.chunk.heading_path},
            {"snippet", h.passage.text},
            {"score", h.score},
            {"bm25_rank", opt(h.bm25_rank)},
            {"vector_rank", opt(h.vector_rank)},
            {"fact_rank", opt(h.fact_rank)},
            {"fact_material", h.fact_rank ? json(h.fact_material) : json(nullptr)}};
  if (with_text) e["text"] = h.chunk.text;
  return e;
}

std::string format_identification(const identification_result& r) {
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

}  // namespace llmaterial::pipeline
