#pragma once
/// The second half of the pipeline: analysis → measurement → retrieval query → hybrid search over
/// the knowledge base → reasoner (built-in, or an LLM with fallback) → identification JSON
/// (conventions.md §6 `identify --json`). Also the knowledge-base plumbing the CLI and daemon share.
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "llmaterial/rag/embedder.hpp"
#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/rag/store.hpp"
#include "llmaterial/server/llm.hpp"
#include "llmaterial/server/pipeline.hpp"

namespace llmaterial::server {

/// Where the knowledge base lives and how it embeds.
struct kb_options {
  std::filesystem::path db;        ///< empty = default_kb_path()
  bool builtin_docs = true;        ///< make sure the shipped kb_docs are in it (a no-op when unchanged)
  std::string embedder = "builtin";///< builtin | ollama | openai
  std::optional<llm_endpoint> embed_endpoint;  ///< for ollama/openai embedders (model = embedding model)
  rag::retrieval_options retrieval;
};

/// $LLMATERIAL_KB, else $XDG_DATA_HOME/llmaterial/kb.sqlite, else ~/.local/share/llmaterial/kb.sqlite.
std::filesystem::path default_kb_path();

/// An open knowledge base with its embedder.
struct knowledge_base {
  rag::knowledge_store store;
  std::unique_ptr<rag::embedder> embedder;
  std::filesystem::path path;
  std::vector<std::string> warnings;
};

/// Opens (creating directories and the file as needed) and loads the shipped documents.
pipeline_result<knowledge_base> open_knowledge_base(const kb_options& options);

/// Adds a file to the knowledge base (parse, chunk, embed, one transaction).
pipeline_result<rag::ingest_report> add_file(knowledge_base& kb, const std::filesystem::path& file);

struct identify_request : analyze_request {
  bool rag = true;                  ///< false = --no-rag: the reasoner sees no retrieved chunks
  std::string llm = "builtin";      ///< builtin | ollama | openai
  llm_settings llm_config;          ///< endpoints for ollama/openai
  kb_options kb;
};

struct identify_result {
  nlohmann::json json;              ///< the analysis JSON plus "identification"
  rag::identification id;
  std::vector<rag::hit> hits;
  std::string query;
  std::optional<analysis> measured;  ///< the DSP result when identify ran the analysis itself
};

/// analyze + identify, opening the knowledge base from request.kb.
pipeline_result<identify_result> identify(const identify_request& request);
/// The same with an already-open knowledge base (eval, the daemon); `kb` may be null with rag = false.
pipeline_result<identify_result> identify_with(knowledge_base* kb, const identify_request& request);
/// Reasoning on an existing analysis (no DSP): retrieval + reasoner.
pipeline_result<identify_result> identify_analysis(knowledge_base* kb, const nlohmann::json& analysis_json,
                                                   const identify_request& request);

/// Readable summary of an identification (material, category, confidence, steps, citations).
std::string format_identification(const identify_result& r);

}  // namespace llmaterial::server
