#pragma once
/// Text embedders. The built-in one needs no download; remote ones (Ollama /api/embed,
/// OpenAI-compatible /v1/embeddings) implement the same interface in the server library.
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/rag/error.hpp"

namespace llmaterial::rag {

class embedder {
 public:
  virtual ~embedder() = default;
  /// Name recorded with every stored vector, e.g. "builtin-hash-ngram-v1" or "ollama:nomic-embed-text".
  virtual std::string model() const = 0;
  virtual int dimension() const = 0;
  /// One L2-normalised vector per text. Errors: backend (unreachable server, bad answer).
  virtual result<std::vector<std::vector<float>>> embed(std::span<const std::string> texts) = 0;
};

/// Deterministic local embedder, model name "builtin-hash-ngram-v1": lower-cased word unigrams and
/// bigrams plus character 3–5-grams of each word, hashed (FNV-1a 64, signed) into `dimension`
/// buckets, sub-linear TF weighting (1 + ln tf) times a fixed IDF prior that down-weights English
/// stop words, numbers, one-letter words and words nearly every chunk of a dielectrics knowledge base
/// contains ("permittivity", "GHz", ...), L2-normalised (text without words → the zero vector).
/// Same text, same vector on every run and machine; no download, no corpus statistics (adding
/// documents never changes existing vectors). Thread-safe. Throws std::invalid_argument for a
/// dimension outside 8..65536 (a programming error, at start-up).
std::unique_ptr<embedder> make_builtin_embedder(int dimension = 512);

}  // namespace llmaterial::rag
