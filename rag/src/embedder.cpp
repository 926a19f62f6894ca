// The built-in embedder (embedder.hpp: make_builtin_embedder). Feature hashing, no model file:
//
//   words   = tokenize_lower(text)  (text_util: letters/digits of any script, case-folded, "6.31" kept whole)
//   idf(w)  = 0.15 for English stop words; 0.35 for words nearly every chunk of this knowledge base
//             has ("permittivity", "relative", "GHz", "dielectric", "loss", "tangent", ...) and for
//             one-letter words; 0.5 for numbers; else 1   (a fixed prior, not fitted to the corpus, so
//             vectors never change when documents are added)
//   features: unigram w                    weight idf(w)
//             bigram (w_i, w_i+1)          weight 0.6·min(idf(w_i), idf(w_i+1))
//             character n-grams, n = 3..5, of "<w>" (code points, so Greek and accents are whole)
//                                          weight 0.5·idf(w)/sqrt(#n-grams of w)   (not for numbers)
//   every feature is hashed (FNV-1a 64 with a per-kind seed, then a 64-bit finaliser); the low bits
//   pick the bucket (mod dimension), the top bit the sign (signed hashing keeps collisions unbiased);
//   equal features are grouped, contributing (1 + ln tf)·weight (the largest weight seen for it);
//   the vector is L2-normalised (an input without words gives the zero vector, cosine 0 to all).
//
// Deterministic across runs and machines (no randomness, no locale, fixed arithmetic order), and
// thread-safe: the scratch buffers are thread_local and reused, so the hot path does not allocate
// per n-gram — only the returned vectors are allocated.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "llmaterial/rag/embedder.hpp"
#include "text_util.hpp"

namespace llmaterial::rag {
namespace {

constexpr std::uint64_t fnv_offset = 14695981039346656037ull;
constexpr std::uint64_t fnv_prime = 1099511628211ull;

inline std::uint64_t fnv1a(std::uint64_t h, const char* p, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(p[i]);
    h *= fnv_prime;
  }
  return h;
}

inline std::uint64_t finalise(std::uint64_t h) noexcept {  // MurmurHash3 fmix64
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  h *= 0xc4ceb9fe1a85ec53ull;
  h ^= h >> 33;
  return h;
}

constexpr std::uint64_t seed_unigram = fnv_offset ^ 0x1;
constexpr std::uint64_t seed_bigram = fnv_offset ^ 0x2;
constexpr std::uint64_t seed_chargram = fnv_offset ^ 0x3;

struct scratch {
  std::string words;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> spans;
  std::vector<float> idf;
  std::vector<std::pair<std::uint64_t, float>> features;
  std::string bracketed;
  std::vector<std::uint32_t> cp_offsets;
};

// Words that nearly every chunk of a radar/dielectrics knowledge base contains, so they say little
// about which chunk answers a query (their IDF in such a corpus is low). Sorted.
constexpr std::string_view k_domain_common[] = {
    "approximately", "coefficient", "dielectric", "dielectrics", "frequencies", "frequency", "ghz", "hz",
    "loss", "material", "materials", "measured", "measurement", "measurements", "mhz", "nominally",
    "permittivities", "permittivity", "properties", "property", "radar", "reflectance", "reflection",
    "relative", "tangent", "thz", "typical", "typically", "value", "values"};

float idf_prior(std::string_view w) {
  if (detail::is_stop_word(w)) return 0.15f;
  if (std::binary_search(std::begin(k_domain_common), std::end(k_domain_common), w)) return 0.35f;
  if (detail::is_number(w)) return 0.5f;
  std::size_t i = 0;
  char32_t cp;
  if (detail::decode_utf8(w, i, cp) && i == w.size()) return 0.35f;  // one letter ("ε", "x")
  return 1.0f;
}

class builtin_embedder final : public embedder {
 public:
  explicit builtin_embedder(int dimension) : dim_(dimension) {}
  std::string model() const override { return "builtin-hash-ngram-v1"; }
  int dimension() const override { return dim_; }

  result<std::vector<std::vector<float>>> embed(std::span<const std::string> texts) override {
    std::vector<std::vector<float>> out;
    out.reserve(texts.size());
    for (const std::string& t : texts) {
      out.emplace_back(std::size_t(dim_), 0.0f);
      embed_one(t, out.back());
    }
    return out;
  }

 private:
  void embed_one(std::string_view text, std::vector<float>& v) const {
    thread_local scratch s;
    detail::tokenize_lower(text, s.words, s.spans);
    s.features.clear();
    s.idf.clear();
    const auto word = [&](std::size_t i) { return std::string_view(s.words).substr(s.spans[i].first, s.spans[i].second); };
    for (std::size_t i = 0; i < s.spans.size(); ++i) s.idf.push_back(idf_prior(word(i)));

    for (std::size_t i = 0; i < s.spans.size(); ++i) {
      const std::string_view w = word(i);
      const float idf = s.idf[i];
      s.features.emplace_back(finalise(fnv1a(seed_unigram, w.data(), w.size())), idf);
      if (i + 1 < s.spans.size()) {
        const std::string_view w2 = word(i + 1);
        std::uint64_t h = fnv1a(seed_bigram, w.data(), w.size());
        h = fnv1a(h, " ", 1);
        h = fnv1a(h, w2.data(), w2.size());
        s.features.emplace_back(finalise(h), 0.6f * std::min(idf, s.idf[i + 1]));
      }
      if (detail::is_number(w)) continue;
      // character n-grams over code points of "<w>"
      s.bracketed.assign(1, '<');
      s.bracketed.append(w);
      s.bracketed.push_back('>');
      s.cp_offsets.clear();
      for (std::uint32_t k = 0; k < s.bracketed.size(); ++k)
        if ((static_cast<unsigned char>(s.bracketed[k]) & 0xC0) != 0x80) s.cp_offsets.push_back(k);
      const std::size_t ncp = s.cp_offsets.size();
      s.cp_offsets.push_back(std::uint32_t(s.bracketed.size()));
      std::size_t count = 0;
      for (std::size_t n = 3; n <= 5; ++n) count += ncp >= n ? ncp - n + 1 : 0;
      if (count == 0) continue;
      const float wgt = 0.5f * idf / std::sqrt(float(count));
      for (std::size_t n = 3; n <= 5; ++n) {
        for (std::size_t st = 0; st + n <= ncp; ++st) {
          const std::uint32_t b = s.cp_offsets[st], e = s.cp_offsets[st + n];
          std::uint64_t h = fnv1a(seed_chargram ^ n, s.bracketed.data() + b, e - b);
          s.features.emplace_back(finalise(h), wgt);
        }
      }
    }
    std::sort(s.features.begin(), s.features.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    const std::uint64_t dim = std::uint64_t(dim_);
    for (std::size_t i = 0; i < s.features.size();) {
      std::size_t j = i;
      float w = 0;
      while (j < s.features.size() && s.features[j].first == s.features[i].first) w = std::max(w, s.features[j++].second);
      const float tf = float(j - i);
      const std::uint64_t h = s.features[i].first;
      const float sign = (h >> 63) ? -1.0f : 1.0f;
      v[std::size_t(h % dim)] += sign * (1.0f + std::log(tf)) * w;
      i = j;
    }
    double norm2 = 0;
    for (float x : v) norm2 += double(x) * x;
    if (norm2 > 0) {
      const float inv = float(1.0 / std::sqrt(norm2));
      for (float& x : v) x *= inv;
    }
  }

  int dim_;
};

}  // namespace

std::unique_ptr<embedder> make_builtin_embedder(int dimension) {
  if (dimension < 8 || dimension > 65536)
    throw std::invalid_argument("builtin embedder: dimension " + std::to_string(dimension) +
                                " is outside 8..65536 (512 is the default)");
  return std::make_unique<builtin_embedder>(dimension);
}

}  // namespace llmaterial::rag
