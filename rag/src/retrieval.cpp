// Hybrid retrieval (store.hpp: hybrid_search): reciprocal rank fusion of BM25 and cosine lists
// (Cormack, Clarke & Büttcher, SIGIR 2009): score(d) = Σ_lists 1/(rrf_k + rank_list(d)). RRF needs no
// score calibration between the two very different scales (bm25 is unbounded, cosine in [−1, 1]).
#include <algorithm>
#include <unordered_map>

#include "llmaterial/rag/store.hpp"

namespace llmaterial::rag {

result<std::vector<hit>> hybrid_search(const knowledge_store& store, embedder& emb, const std::string& query,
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
    h.score = add;
    fused.push_back(std::move(h));
  }
  auto best_rank = [](const hit& h) {
    return std::min(h.bm25_rank.value_or(1 << 30), h.vector_rank.value_or(1 << 30));
  };
  std::sort(fused.begin(), fused.end(), [&](const hit& a, const hit& b) {
    if (a.score != b.score) return a.score > b.score;
    if (best_rank(a) != best_rank(b)) return best_rank(a) < best_rank(b);
    return a.chunk.id < b.chunk.id;
  });
  if (fused.size() > std::size_t(options.k)) fused.resize(std::size_t(options.k));
  return fused;
}

}  // namespace llmaterial::rag
