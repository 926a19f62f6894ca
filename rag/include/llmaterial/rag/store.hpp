#pragma once
/// The knowledge base on SQLite: documents → chunks (with page provenance) → FTS5 index and
/// embedding BLOBs. WAL mode; each document is ingested in one transaction (a crash or kill
/// mid-ingest leaves no half document); schema migrations by `PRAGMA user_version`.
/// Tables (schema v3; store.cpp has the columns): meta, documents, chunks (with page marks), chunk_fts (FTS5 with external content = chunks,
/// kept in step by triggers; tokenizer "porter unicode61 remove_diacritics 2"), embeddings (chunk_id,
/// model, dim, vector BLOB of dim little-endian float32). Deleting a document cascades to its chunks,
/// their FTS rows and embeddings. Documents are parsed, chunked and embedded before their write
/// transaction, so a failing embedder leaves nothing behind either.
/// Not thread-safe: one owner (the daemon runs it on one serial executor).
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/rag/document.hpp"
#include "llmaterial/rag/embedder.hpp"
#include "llmaterial/rag/error.hpp"

namespace llmaterial::rag {

struct document_info {
  long long id = 0;
  std::string name;
  std::string title;
  std::string format;
  std::string content_hash;
  int pages = 0;
  int chunks = 0;
  std::string added_utc;
  bool builtin = false;  ///< shipped kb_docs (as opposed to user uploads)
};

struct ingest_report {
  document_info document;
  enum class outcome { added, unchanged, replaced } result = outcome::added;
  std::vector<std::string> warnings;
};

struct stored_chunk {
  long long id = 0;
  long long document_id = 0;
  std::string document;  ///< document name
  int ordinal = 0;
  int page_start = 1, page_end = 1;
  std::string heading_path;
  std::string text;
  std::vector<page_mark> page_marks;  ///< page changes inside `text` (page_at); empty in stores older than v3
  bool paged = false;                 ///< the document has pages (a PDF): citations name one
};

/// The part of a hit's chunk that matched the query (knowledge_store::mark_passages).
struct matched_passage {
  std::string text;         ///< ≤ ~width bytes around the best run of query terms, each wrapped in **…**; "…" where cut
  std::size_t offset = 0;   ///< byte offset in the chunk's text of its first matched term (or of the window)
  int page = 1;             ///< the page that term is on (page_at)
  bool matched = false;     ///< false: no query term occurs in the chunk (a vector- or fact-only hit); text = its opening
};

/// One retrieval hit.
struct hit {
  stored_chunk chunk;
  double score = 0;                 ///< higher = better: RRF (hybrid_search), −bm25 (search_bm25), cosine (search_vector)
  std::optional<int> bm25_rank;     ///< 1-based rank in the FTS5 BM25 list
  std::optional<int> vector_rank;   ///< 1-based rank in the cosine list
  std::optional<double> bm25;       ///< raw FTS5 bm25() (lower = better, as SQLite reports)
  std::optional<double> cosine;
  std::optional<int> fact_rank = std::nullopt;         ///< 1-based rank in the fact-index list (search_facts)
  std::optional<double> fact_distance = std::nullopt;  ///< 0 = a stated material's Γ_f range contains the measurement
  std::string fact_material = {};                      ///< the material whose stated fact matched (fact list only)
  matched_passage passage = {};                        ///< filled by hybrid_search (mark_passages)
};

/// What the fact index is searched for: a measured Fresnel coefficient Γ_f (normal-incidence
/// equivalent) with its uncertainty as a split normal (σ below and above the value).
struct reflection_target {
  double value = 0;
  double sigma_lo = 0;
  double sigma_hi = 0;
  static constexpr double z_tolerance = 2.5;  ///< spans farther than this many σ do not match
};

/// Where an ingest is: called with "parsing", "chunking", "embedding" (done = chunks embedded so
/// far of total, after each batch) and "indexing" (the write transaction), in that order; done and
/// total are 0 where they mean nothing. Called on the ingesting thread; may be empty.
using ingest_progress = std::function<void(std::string_view stage, std::size_t done, std::size_t total)>;

class knowledge_store {
 public:
  /// Opens or creates the store at `path` (":memory:" for tests), migrating the schema; sets WAL,
  /// synchronous=NORMAL, foreign keys, mmap. Errors: storage (cannot open, newer schema than this
  /// build knows, not a database or corrupt), each naming the file and what to do.
  static result<knowledge_store> open(const std::string& path);
  /// Movable, not copyable (it owns the SQLite connection).
  knowledge_store(knowledge_store&&) noexcept;
  knowledge_store& operator=(knowledge_store&&) noexcept;
  ~knowledge_store();

  /// Parses, chunks, embeds and stores a document in one transaction. Same content hash as a
  /// stored document (under this or another name) → unchanged (no-op; a warning names the other
  /// one); same name with other content → replaced: old chunks, FTS rows and embeddings go, the
  /// document keeps its id. A text-less document is refused (no_text).
  /// Errors: those of parse_document, mismatch (the store's embeddings come from another model or
  /// dimension: "store embeds with X (dim 512); reindex or use X"), backend, storage.
  result<ingest_report> add_document(std::span<const std::byte> bytes, const std::string& name, embedder& emb,
                                     bool builtin = false, const chunk_options& options = {},
                                     const ingest_progress& progress = {});
  /// Lists the stored documents in id order.
  result<std::vector<document_info>> list_documents() const;
  /// Removes a document with its chunks, FTS rows and embeddings (one transaction). Errors: not_found.
  result<void> remove_document(long long id);
  /// The document stored under `name` (the upload's file name), if any.
  result<std::optional<document_info>> find_document(const std::string& name) const;
  /// One chunk with its document name and pages. Errors: not_found.
  result<stored_chunk> get_chunk(long long id) const;
  /// Re-embeds every chunk with `emb` (one transaction: on failure the old embeddings stay) and
  /// records its model and dimension. Returns the number of chunks embedded.
  result<int> reindex(embedder& emb);
  /// The embedding model and dimension recorded in the store (empty before the first document).
  std::optional<std::pair<std::string, int>> embedding_model() const;
  /// Errors: mismatch when the store has a recorded model and `emb` differs in name or dimension
  /// (the message names both and says to reindex). OK for an empty store.
  result<void> check_embedder(const embedder& emb) const;
  /// Number of stored chunks (0 when the query fails).
  long long chunk_count() const;

  /// FTS5 BM25 search (query terms OR-ed, tokens sanitised so user text never breaks MATCH syntax;
  /// English stop words dropped unless the query has nothing else). Stores of up to 4000 chunks get
  /// exact BM25 over all terms. Larger ones bound the work (bm25() costs ~1 µs per matching row):
  /// each term's document frequency is probed, the most selective terms whose matches total ≤ 4000
  /// rows are kept (always at least the rarest; decimal numbers are left to the vector side), and
  /// if even the rarest term matches more than 4000 chunks only its first 4000 (by chunk id) are
  /// ranked — such a term says little anyway. Errors: invalid_argument (k < 1), storage.
  result<std::vector<hit>> search_bm25(const std::string& query, int k) const;
  /// Brute-force cosine over the stored embeddings: a contiguous int8 copy (per-row scale) is cached
  /// in memory and rebuilt after writes; the best 2k+32 candidates are re-scored exactly from the
  /// stored floats, so `cosine` is exact. A zero query vector gives no hits. Errors: mismatch when
  /// the vector's length is not the store's dimension; invalid_argument (k < 1, NaN); storage.
  result<std::vector<hit>> search_vector(std::span<const float> query_vector, int k) const;
  /// The fact index: chunks that state a material fact (permittivity, apparent permittivity,
  /// half-space reflection, conductor, a thin wall's reflection, a container's wall) whose
  /// predicted Γ_f interval [a, b] comes within z_tolerance σ of the target; ranked by the
  /// likelihood of the measurement under that fact — the split-normal probability mass on [a, b]
  /// divided by b − a (the density averaged over what the fact allows, so a narrow statement that
  /// matches beats a broad one that merely contains the value) — then by chunk id. A chunk counts
  /// with its best fact. `fact_distance` = the distance in σ from the value to [a, b] (0 inside).
  /// Errors: invalid_argument (k < 1, non-finite or negative σ), storage.
  result<std::vector<hit>> search_facts(const reflection_target& target, int k) const;
  /// Fills each hit's `passage`: the window of at most `width` bytes of its chunk holding the most
  /// distinct query terms as FTS5 matches them (its own tokenizer, so stemmed and case- and
  /// diacritic-folded: "reflecting" finds "reflection"; found with FTS5's highlight()), the terms
  /// wrapped in **…**, newlines as spaces, "…" where text was cut, and the page of its first term
  /// from the chunk's page marks. A chunk no term occurs in gets its opening and page_start.
  /// Errors: storage.
  result<void> mark_passages(const std::string& query, std::span<hit> hits, std::size_t width = 240) const;

 private:
  struct impl;
  explicit knowledge_store(std::unique_ptr<impl> p);
  std::unique_ptr<impl> impl_;
};

struct retrieval_options {
  int k = 6;                 ///< hits returned
  int candidates = 30;       ///< taken from each list before fusion
  double rrf_k = 60.0;       ///< reciprocal-rank-fusion constant
  /// With a reflection target: the best chunk of each of the first `evidence` distinct materials
  /// of the fact-index list (the stated materials under which the measurement is most likely, all
  /// within z_tolerance σ) is always among the k hits, replacing the lowest-ranked others when
  /// fusion left it out. At most k / 2.
  int evidence = 3;
};

/// Hybrid retrieval: BM25 and cosine lists (`candidates` each) fused by reciprocal rank fusion
/// (score = Σ 1/(rrf_k + rank) over the lists a chunk is in); ties go to the better single rank,
/// then the lower chunk id. Each hit has both ranks, raw bm25 and cosine where present, and its
/// matched passage (mark_passages).
/// Errors: mismatch when `emb` is not the store's model, backend, invalid_argument (k < 1), storage.
result<std::vector<hit>> hybrid_search(const knowledge_store& store, embedder& emb, const std::string& query,
                                       const retrieval_options& options = {});
/// The same with a measured reflection: the fact-index list (search_facts, `candidates` long)
/// joins the fusion as a third list, and the best chunk of each of its first `options.evidence`
/// distinct materials is kept among the k hits.
result<std::vector<hit>> hybrid_search(const knowledge_store& store, embedder& emb, const std::string& query,
                                       const std::optional<reflection_target>& target,
                                       const retrieval_options& options = {});

}  // namespace llmaterial::rag
