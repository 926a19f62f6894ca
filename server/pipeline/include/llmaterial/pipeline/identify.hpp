#pragma once
/// The second half of the pipeline: analysis → measurement → retrieval query → hybrid search over
/// the knowledge base → reasoner → identification (conventions.md §6 `identify --json`). Also the
/// knowledge-base plumbing the CLI and the daemon share. The reasoner and the embedder are handed
/// in (llm::make_reasoner, llm::make_embedder), so this layer never opens a socket.
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/rag/embedder.hpp"
#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/rag/store.hpp"

namespace llmaterial::pipeline {

/// $LLMATERIAL_KB, else $XDG_DATA_HOME/llmaterial/kb.sqlite, else ~/.local/share/llmaterial/kb.sqlite.
std::filesystem::path default_kb_path();

/// An open knowledge base with its embedder. Not thread-safe (one owner: the CLI, or the
/// daemon's serial database executor).
struct knowledge_base {
  rag::knowledge_store store;
  std::unique_ptr<rag::embedder> embedder;
  std::filesystem::path path;
  std::vector<std::string> warnings;
};

/// Opens `path` (":memory:" for tests; parent directories are created), takes ownership of
/// `embedder`, and loads the shipped documents when `builtin_docs` (a no-op when unchanged).
/// Errors: io, storage, mismatch (the store embeds with another model).
result<knowledge_base> open_knowledge_base(const std::filesystem::path& path, std::unique_ptr<rag::embedder> embedder,
                                           bool builtin_docs = true);

/// Adds a document (parse, chunk, embed, one transaction). `name` is the file name shown in
/// citations. Errors: invalid_document, mismatch, backend, storage.
result<rag::ingest_report> add_document(knowledge_base& kb, std::span<const std::byte> bytes, const std::string& name,
                                        const rag::ingest_progress& progress = {});

/// The reasoner stage: turns a measurement and the retrieved hits (`rag` = whether they came from
/// retrieval) into an identification. Must be callable from several threads at once.
using reasoner = std::function<rag::identification(const rag::measurement&, std::span<const rag::hit>, bool rag)>;
/// rag::builtin_identify: offline, deterministic.
reasoner builtin_reasoner();

struct identify_options {
  bool rag = true;                  ///< false = --no-rag: the reasoner sees no retrieved chunks
  rag::retrieval_options retrieval;
};

/// What identify produced, beside the analysis it reasoned on.
struct identification_result {
  rag::identification id;
  std::vector<rag::hit> hits;
  std::string query;
  double retrieval_ms = 0;
  double reasoning_ms = 0;
};

/// The measurement the reasoners see, from an analysis (the same values as its JSON).
rag::measurement measurement_of(const analysis& a);

/// Retrieval (when options.rag; `kb` may be null otherwise) + reasoning on an analysis.
/// Errors: invalid_argument (rag without a knowledge base), and those of hybrid_search.
result<identification_result> identify(const analysis& a, knowledge_base* kb, const identify_options& options,
                                       const reasoner& reason);
/// The same on an analysis JSON read back from a file (eval of stored analyses).
result<identification_result> identify_measurement(const rag::measurement& m, knowledge_base* kb,
                                                   const identify_options& options, const reasoner& reason);

/// The `identification` object of `identify --json`: rag::to_json plus `query` and `retrieved`
/// (every hit with score and its rank in each list).
nlohmann::json identification_to_json(const identification_result& r);

/// One retrieval hit as JSON, the same in `retrieved`, `GET /kb/search` and `kb search --json`:
/// document, chunk_id, page (the PDF page of the matched passage; null for Markdown and text), page_start, page_end, heading, snippet
/// (the matched passage, terms in **…**), score, bm25_rank, vector_rank, fact_rank, fact_material
/// (null where absent), and the chunk's whole `text` when `with_text`.
nlohmann::json hit_to_json(const rag::hit& h, bool with_text);

/// A stored chunk as JSON (GET /kb/chunks/{id}): chunk_id, document, page_start, page_end,
/// heading, text, and `pages` — where the text moves to another page ([{offset, page}], byte
/// offsets into text; empty for one page) — for PDFs; `paged` false for Markdown and text.
nlohmann::json chunk_to_json(const rag::stored_chunk& c);

/// Readable summary of an identification (material, category, confidence, steps, citations).
std::string format_identification(const identification_result& r);

}  // namespace llmaterial::pipeline
