// The reasoner and embedder factories the pipeline is handed (llm.hpp).
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

pipeline::reasoner make_reasoner(std::optional<llm_settings> settings) {
  if (!settings || settings->endpoints.empty()) return pipeline::builtin_reasoner();
  return [s = std::move(*settings)](const rag::measurement& m, std::span<const rag::hit> hits, bool rag) {
    return identify_with_fallback(&s, m, hits, rag);
  };
}

pipeline::result<std::unique_ptr<rag::embedder>> make_embedder(const std::string& name,
                                                               const std::optional<llm_endpoint>& endpoint,
                                                               std::vector<std::string>* warnings) {
  using pipeline::error_kind;
  if (name == "builtin") return rag::make_builtin_embedder();
  if (name != "ollama" && name != "openai")
    return pipeline::fail(error_kind::invalid_argument, "unknown embedder '" + name + "' (builtin, ollama or openai)");
  if (!endpoint)
    return pipeline::fail(error_kind::invalid_argument, "embedder '" + name + "' needs an endpoint (URL and embedding model)");
  if (name == "ollama") return make_ollama_embedder(*endpoint);
  llm_endpoint e = *endpoint;
  if (e.model.empty()) {
    // The store records the embedding model's name, so it must be the server's real one.
    auto served = first_served_model(e);
    if (!served)
      return pipeline::fail(error_kind::backend, "no embedding model given (--embed-model) and none found: " + served.error().message);
    e.model = served->model;
    if (!served->warning.empty() && warnings) warnings->push_back(served->warning);
  }
  return make_openai_embedder(e);
}

}  // namespace llmaterial::llm
