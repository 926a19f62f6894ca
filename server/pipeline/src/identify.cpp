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
  for (const auto& h : r.hits) {
    json e = {{"chunk_id", h.chunk.id}, {"document", h.chunk.document}, {"score", h.score}};
    e["page"] = h.chunk.page_start;
    if (h.bm25_rank) e["bm25_rank"] = *h.bm25_rank;
    if (h.vector_rank) e["vector_rank"] = *h.vector_rank;
    if (h.fact_rank) {
      e["fact_rank"] = *h.fact_rank;
      e["fact_material"] = h.fact_material;
    }
    retrieved.push_back(std::move(e));
  }
  j["retrieved"] = std::move(retrieved);
  return j;
}

std::string matching_passage(std::string_view text, std::string_view query, std::size_t width) {
  auto lower = [](std::string_view s) {
    std::string o(s);
    for (auto& ch : o) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    return o;
  };
  auto is_word = [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || (static_cast<unsigned char>(ch) & 0x80); };
  std::vector<std::string> words;
  const std::string q = lower(query);
  for (std::size_t i = 0; i < q.size();) {
    while (i < q.size() && !is_word(q[i])) ++i;
    std::size_t j = i;
    while (j < q.size() && is_word(q[j])) ++j;
    if (j - i >= 3 && std::find(words.begin(), words.end(), q.substr(i, j - i)) == words.end()) words.push_back(q.substr(i, j - i));
    i = j;
  }
  const std::string lt = lower(text);
  // Word starts of every query word in the text.
  std::vector<std::pair<std::size_t, std::size_t>> hits;  // (position, word index)
  for (std::size_t w = 0; w < words.size(); ++w) {
    for (std::size_t pos = lt.find(words[w]); pos != std::string::npos; pos = lt.find(words[w], pos + 1)) {
      if (pos > 0 && is_word(lt[pos - 1])) continue;
      hits.emplace_back(pos, w);
    }
  }
  std::sort(hits.begin(), hits.end());
  std::size_t best_start = 0;
  std::size_t best_count = 0;
  for (std::size_t i = 0; i < hits.size(); ++i) {
    std::vector<bool> seen(words.size());
    std::size_t distinct = 0;
    for (std::size_t k = i; k < hits.size() && hits[k].first < hits[i].first + width; ++k)
      if (!seen[hits[k].second]) seen[hits[k].second] = true, ++distinct;
    if (distinct > best_count) best_count = distinct, best_start = hits[i].first;
  }
  std::size_t start = best_count ? (best_start > width / 4 ? best_start - width / 4 : 0) : 0;
  while (start > 0 && (static_cast<unsigned char>(text[start]) & 0xC0) == 0x80) --start;  // UTF-8 boundary
  std::size_t end = std::min(text.size(), start + width);
  while (end < text.size() && (static_cast<unsigned char>(text[end]) & 0xC0) == 0x80) ++end;
  std::string out = start > 0 ? "…" : "";
  for (std::size_t i = start; i < end;) {
    std::size_t len = 0;
    if (i == 0 || !is_word(lt[i - 1])) {
      for (const auto& w : words)
        if (lt.compare(i, w.size(), w) == 0) len = std::max(len, w.size());
    }
    if (len) {
      std::size_t j = i + len;
      while (j < end && is_word(lt[j])) ++j;  // mark the whole word ("reflect" → **reflection**)
      out += "**" + std::string(text.substr(i, j - i)) + "**";
      i = j;
    } else {
      out += text[i] == '\n' ? ' ' : text[i];
      ++i;
    }
  }
  if (end < text.size()) out += "…";
  return out;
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
