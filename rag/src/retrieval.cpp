// Hybrid retrieval (store.hpp: hybrid_search): reciprocal rank fusion of BM25, cosine and — when the
// measurement is known — fact-index lists (Cormack, Clarke & Büttcher, SIGIR 2009):
// score(d) = Σ_lists 1/(rrf_k + rank_list(d)). RRF needs no score calibration between the very
// different scales (bm25 is unbounded, cosine in [−1, 1], fact distances in tolerance units).
//
// Why a fact list, and why reserved evidence slots: the query text carries the measured numbers,
// but neither BM25 nor a hashed bag-of-words embedding can tell that "about 25 (range 23 to 28)"
// contains a measured 24.6, so a short uploaded document that is the only one to describe the
// measured material ranks far below the long shipped documents that share the query's vocabulary
// (measured: 56th of the fused list for the zirconia test). The fact list ranks chunks by what they
// *state*; the evidence slots make sure the best statements that fit reach the reasoner even when
// the text lists disagree, since a candidate the reasoner never sees cannot be identified.
#include <algorithm>
#include <string>
#include <unordered_map>

#include "fact_extraction.hpp"
#include "llmaterial/rag/store.hpp"

namespace llmaterial::rag {

result<std::vector<hit>> hybrid_search(const knowledge_store& store, embedder& emb, const std::string& query,
                                       const retrieval_options& options) {
  return hybrid_search(store, emb, query, std::nullopt, options);
}

result<std::vector<hit>> hybrid_search(const knowledge_store& store, embedder& emb, const std::string& query,
                                       const std::optional<reflection_target>& target,
                                       const retrieval_options& options) {
  if (options.k < 1)
    return fail(error_kind::invalid_argument, "hybrid_search: k must be at least 1 (got " + std::to_string(options.k) + ")");
  if (!(options.rrf_k > 0))
    return fail(error_kind::invalid_argument, "hybrid_search: rrf_k must be positive (got " + std::to_string(options.rrf_k) + ")");
  if (auto r = store.check_embedder(emb); !r) return tl::unexpected(r.error());
  const int candidates = std::max(options.candidates, options.k);

  auto lexical = store.search_bm25(query, candidates);
  if (!lexical) return tl::unexpected(lexical.error());
  std::vector<hit> semantic;
  if (store.embedding_model()) {
    const std::string texts[1] = {query};
    auto qv = emb.embed(texts);
    if (!qv) {
      error e = qv.error();
      e.message = "embedding the query with " + emb.model() + " failed: " + e.message;
      return tl::unexpected(std::move(e));
    }
    if (qv->size() != 1)
      return fail(error_kind::backend, "embedder " + emb.model() + " returned " + std::to_string(qv->size()) +
                                           " vectors for one query");
    auto v = store.search_vector(qv->front(), candidates);
    if (!v) return tl::unexpected(v.error());
    semantic = std::move(*v);
  }

  std::vector<hit> fused;
  std::unordered_map<long long, std::size_t> index;
  fused.reserve(lexical->size() + semantic.size());
  for (hit& h : *lexical) {
    index.emplace(h.chunk.id, fused.size());
    h.score = 1.0 / (options.rrf_k + *h.bm25_rank);
    fused.push_back(std::move(h));
  }
  for (hit& h : semantic) {
    const double add = 1.0 / (options.rrf_k + *h.vector_rank);
    if (auto it = index.find(h.chunk.id); it != index.end()) {
      hit& f = fused[it->second];
      f.score += add;
      f.vector_rank = h.vector_rank;
      f.cosine = h.cosine;
      continue;
    }
    index.emplace(h.chunk.id, fused.size());
    h.score = add;
    fused.push_back(std::move(h));
  }
  std::vector<long long> evidence;  // chunk ids of exact fact matches, best first
  if (target) {
    auto facts = store.search_facts(*target, candidates);
    if (!facts) return tl::unexpected(facts.error());
    // Evidence goes to distinct materials: five shipped chunks that all state water must not
    // take every slot from the one upload that states the measured material.
    std::vector<std::string> evidence_materials;
    for (hit& h : *facts) {
      const double add = 1.0 / (options.rrf_k + *h.fact_rank);
      const std::string key = detail::material_key(h.fact_material);
      if (int(evidence.size()) < std::min(options.evidence, options.k / 2) &&
          std::find(evidence_materials.begin(), evidence_materials.end(), key) == evidence_materials.end()) {
        evidence.push_back(h.chunk.id);
        evidence_materials.push_back(key);
      }
      if (auto it = index.find(h.chunk.id); it != index.end()) {
        hit& f = fused[it->second];
        f.score += add;
        f.fact_rank = h.fact_rank;
        f.fact_distance = h.fact_distance;
        f.fact_material = std::move(h.fact_material);
        continue;
      }
      index.emplace(h.chunk.id, fused.size());
      h.score = add;
      fused.push_back(std::move(h));
    }
  }
  auto best_rank = [](const hit& h) {
    return std::min({h.bm25_rank.value_or(1 << 30), h.vector_rank.value_or(1 << 30), h.fact_rank.value_or(1 << 30)});
  };
  std::sort(fused.begin(), fused.end(), [&](const hit& a, const hit& b) {
    if (a.score != b.score) return a.score > b.score;
    if (best_rank(a) != best_rank(b)) return best_rank(a) < best_rank(b);
    return a.chunk.id < b.chunk.id;
  });
  const std::size_t k = std::size_t(options.k);
  if (fused.size() > k) {
    // Evidence left below the cut moves up, taking the places of the lowest-ranked others (which
    // keeps the fused order among everything that stays).
    std::vector<char> keep(fused.size(), 0);
    std::size_t kept = 0;
    auto is_evidence = [&](const hit& h) { return std::find(evidence.begin(), evidence.end(), h.chunk.id) != evidence.end(); };
    for (std::size_t i = 0; i < fused.size(); ++i)
      if (is_evidence(fused[i])) {
        keep[i] = 1;
        ++kept;
      }
    for (std::size_t i = 0; i < fused.size() && kept < k; ++i)
      if (!keep[i]) {
        keep[i] = 1;
        ++kept;
      }
    std::vector<hit> top;
    top.reserve(k);
    for (std::size_t i = 0; i < fused.size(); ++i)
      if (keep[i]) top.push_back(std::move(fused[i]));
    fused = std::move(top);
  }
  if (auto r = store.mark_passages(query, fused); !r) return tl::unexpected(r.error());
  return fused;
}

}  // namespace llmaterial::rag
