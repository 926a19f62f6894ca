// Remote embedders: Ollama POST /api/embed and OpenAI-compatible POST /v1/embeddings (peers.md
// B.1, E.11). Both send batches, check the answer's shape and L2-normalise, because the store's
// cosine search assumes unit vectors and not every server normalises.
#include <cmath>
#include <mutex>

#include "llm_internal.hpp"
#include "llmaterial/llm/http_client.hpp"
#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

namespace {

constexpr std::size_t batch_size = 64;  // keeps request bodies and server batches modest

rag::result<std::vector<float>> to_vector(const nlohmann::json& v, const std::string& where) {
  if (!v.is_array() || v.empty())
    return rag::fail(rag::error_kind::backend, where + ": an embedding is not a non-empty list of numbers");
  std::vector<float> out;
  out.reserve(v.size());
  double norm = 0;
  for (const auto& x : v) {
    if (!x.is_number()) return rag::fail(rag::error_kind::backend, where + ": an embedding holds a non-number");
    const double d = x.get<double>();
    if (!std::isfinite(d)) return rag::fail(rag::error_kind::backend, where + ": an embedding holds NaN or infinity");
    out.push_back(static_cast<float>(d));
    norm += d * d;
  }
  norm = std::sqrt(norm);
  if (norm > 0)
    for (float& f : out) f = static_cast<float>(f / norm);
  return out;
}

class remote_embedder final : public rag::embedder {
 public:
  remote_embedder(llm_endpoint e, int dimension, bool ollama)
      : e_(std::move(e)), ollama_(ollama), dim_(dimension) {}

  std::string model() const override { return (ollama_ ? "ollama:" : "openai:") + e_.model; }

  int dimension() const override {
    std::lock_guard lock(mu_);
    if (dim_ > 0) return dim_;
    // Unknown until the server answered once; ask with a one-word probe.
    const std::string probe = "dimension";
    auto r = post({&probe, 1});
    if (r && !r->empty()) dim_ = static_cast<int>((*r)[0].size());
    return dim_;
  }

  rag::result<std::vector<std::vector<float>>> embed(std::span<const std::string> texts) override {
    std::vector<std::vector<float>> all;
    all.reserve(texts.size());
    for (std::size_t i = 0; i < texts.size(); i += batch_size) {
      auto part = post(texts.subspan(i, std::min(batch_size, texts.size() - i)));
      if (!part) return tl::unexpected(part.error());
      for (auto& v : *part) all.push_back(std::move(v));
    }
    if (!all.empty()) {
      std::lock_guard lock(mu_);
      const int d = static_cast<int>(all[0].size());
      if (dim_ == 0) dim_ = d;
      if (d != dim_)
        return rag::fail(rag::error_kind::mismatch, who() + " returned vectors of dimension " + std::to_string(d) +
                                                        ", expected " + std::to_string(dim_));
    }
    return all;
  }

 private:
  std::string who() const { return (ollama_ ? "ollama embedder at " : "openai embedder at ") + e_.base_url + " (model " + e_.model + ")"; }

  rag::result<std::vector<std::vector<float>>> post(std::span<const std::string> texts) const {
    if (texts.empty()) return std::vector<std::vector<float>>{};
    nlohmann::json input = nlohmann::json::array();
    for (const auto& t : texts) input.push_back(t);
    http_request req;
    req.method = "POST";
    nlohmann::json body = {{"model", e_.model}, {"input", std::move(input)}};
    if (ollama_) {
      req.url = detail::join_url(e_.base_url, "/api/embed");
      body["truncate"] = false;  // an over-long chunk should be an error, not a silent cut
      if (!e_.keep_alive.empty()) body["keep_alive"] = e_.keep_alive;
    } else {
      req.url = detail::openai_url(e_.base_url, "/embeddings");
      body["encoding_format"] = "float";
    }
    if (!e_.api_key.empty()) req.headers.emplace_back("Authorization", "Bearer " + e_.api_key);
    req.body = body.dump();
    req.timeouts = detail::timeouts_of(e_, std::nullopt);
    auto res = http_fetch(req);
    if (!res) return rag::fail(rag::error_kind::backend, who() + ": " + detail::from_http(res.error(), e_, false).message);
    if (res->status < 200 || res->status >= 300)
      return rag::fail(rag::error_kind::backend, who() + ": " + detail::from_status(*res, req.url, e_).message);
    if (!res->complete)
      return rag::fail(rag::error_kind::backend, who() + ": the answer was cut off (" + res->incomplete_reason + ")");
    const auto j = nlohmann::json::parse(res->body, nullptr, false);
    if (j.is_discarded() || !j.is_object())
      return rag::fail(rag::error_kind::backend, who() + ": the answer is not JSON: " + error_body_message(res->body));
    if (j.contains("error"))
      return rag::fail(rag::error_kind::backend, who() + ": " + error_body_message(res->body));

    std::vector<std::vector<float>> out(texts.size());
    if (ollama_) {
      const auto it = j.find("embeddings");  // always 2-D, even for one input
      if (it == j.end() || !it->is_array())
        return rag::fail(rag::error_kind::backend,
                         who() + ": the answer has no \"embeddings\" list (is this /api/embed of Ollama >= 0.3?)");
      if (it->size() != texts.size())
        return rag::fail(rag::error_kind::backend, who() + ": " + std::to_string(it->size()) + " vectors for " +
                                                       std::to_string(texts.size()) + " texts");
      for (std::size_t i = 0; i < texts.size(); ++i) {
        auto v = to_vector((*it)[i], who());
        if (!v) return tl::unexpected(v.error());
        out[i] = std::move(*v);
      }
    } else {
      const auto it = j.find("data");
      if (it == j.end() || !it->is_array())
        return rag::fail(rag::error_kind::backend, who() + ": the answer has no \"data\" list");
      if (it->size() != texts.size())
        return rag::fail(rag::error_kind::backend, who() + ": " + std::to_string(it->size()) + " vectors for " +
                                                       std::to_string(texts.size()) + " texts");
      std::vector<bool> seen(texts.size(), false);
      for (std::size_t k = 0; k < it->size(); ++k) {
        const auto& d = (*it)[k];
        // Results are matched by `index`, not by position.
        const std::size_t idx = d.contains("index") && d["index"].is_number_unsigned() ? d["index"].get<std::size_t>() : k;
        if (idx >= texts.size() || seen[idx])
          return rag::fail(rag::error_kind::backend, who() + ": bad or repeated index " + std::to_string(idx));
        auto v = to_vector(d.value("embedding", nlohmann::json()), who());
        if (!v) return tl::unexpected(v.error());
        out[idx] = std::move(*v);
        seen[idx] = true;
      }
    }
    const std::size_t d0 = out[0].size();
    for (const auto& v : out)
      if (v.size() != d0)
        return rag::fail(rag::error_kind::backend, who() + ": vectors of different dimensions in one answer");
    return out;
  }

  llm_endpoint e_;
  bool ollama_;
  mutable std::mutex mu_;
  mutable int dim_;
};

}  // namespace

std::unique_ptr<rag::embedder> make_ollama_embedder(const llm_endpoint& e, int dimension) {
  return std::make_unique<remote_embedder>(e, dimension, true);
}

std::unique_ptr<rag::embedder> make_openai_embedder(const llm_endpoint& e, int dimension) {
  return std::make_unique<remote_embedder>(e, dimension, false);
}

}  // namespace llmaterial::llm
