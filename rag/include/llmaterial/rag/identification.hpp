#pragma once
/// The identification result (conventions.md §6 `identify --json`, "identification" object) and
/// the JSON schema an LLM's final answer must satisfy.
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "llmaterial/rag/error.hpp"

namespace llmaterial::rag {

/// conventions.md §5.
inline constexpr const char* categories[] = {"metal",  "glass",      "ceramic", "plastic", "wood", "paper",
                                             "liquid", "biological", "mineral", "foam",    "unknown"};
bool is_category(const std::string& c) noexcept;

struct candidate {
  std::string material;
  std::string category;
  double score = 0;  ///< 0..1, higher = better fit
};

struct citation {
  std::string document;  ///< document name (file name as uploaded)
  long long chunk_id = 0;
  std::optional<int> page;  ///< 1-based page for PDFs
  std::string text;         ///< the cited passage (the chunk text, possibly shortened)
};

struct identification {
  std::string material = "unknown";  ///< free text from the knowledge base
  std::string category = "unknown";
  double confidence = 0;             ///< 0..1
  std::vector<candidate> candidates; ///< best first
  std::vector<std::string> reasoning;///< numbered steps, each citing [chunk ids] it used
  std::vector<citation> citations;
  std::string backend = "builtin";   ///< builtin | ollama | openai
  bool rag = true;                   ///< whether retrieval was used
  std::vector<std::string> warnings; ///< e.g. "ollama unreachable at ...: fell back to builtin"
  std::optional<std::string> model;  ///< LLM model name when an LLM answered
  std::optional<std::string> thinking; ///< the model's reasoning trace, when it sent one
};

nlohmann::json to_json(const identification& id);

/// JSON schema (draft 2020-12 subset that Ollama `format` and OpenAI `response_format` accept)
/// of the final answer an LLM must give: {material, category, confidence, candidates, reasoning,
/// cited_chunk_ids}.
const nlohmann::json& answer_schema();

/// Validates an LLM's final answer against answer_schema() and the allowed chunk ids, and fills
/// an identification (citations are resolved by the caller). Errors: invalid_argument naming the
/// offending field ("category 'stone' is not one of metal, glass, ...").
result<identification> identification_from_answer(const nlohmann::json& answer,
                                                  const std::vector<long long>& allowed_chunk_ids);

}  // namespace llmaterial::rag
