// The identification result's JSON form and the schema of an LLM's final answer.
//
// The schema stays inside the subset that every peer we speak to accepts for constrained decoding
// (peers.md C.3, E.5): Ollama `format`, OpenAI strict `json_schema` (every property required,
// `additionalProperties: false`), llama.cpp's schema-to-grammar converter and vLLM's xgrammar.
// Hence no `oneOf`, no `pattern`, no `format`; `minimum`/`maximum` on numbers are ignored by some
// grammars, so identification_from_answer() checks them again.
#include "llmaterial/rag/identification.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <string_view>

namespace llmaterial::rag {

namespace {

std::string category_list() {
  std::string out;
  for (const char* c : categories) {
    if (!out.empty()) out += ", ";
    out += c;
  }
  return out;
}

nlohmann::json category_enum() {
  nlohmann::json e = nlohmann::json::array();
  for (const char* c : categories) e.push_back(c);
  return e;
}

std::string type_name(const nlohmann::json& v) { return v.type_name(); }

std::string shorten(const std::string& s, std::size_t n = 60) {
  if (s.size() <= n) return s;
  return s.substr(0, n) + "...";
}

std::string trim(std::string s) {
  const auto not_space = [](unsigned char ch) { return ch != ' ' && ch != '\t' && ch != '\n' && ch != '\r'; };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  return s;
}

// Every check below names the field by its JSON path so the retry prompt (and a user reading the
// final error) can see exactly what the model got wrong.
result<std::string> get_string(const nlohmann::json& obj, const std::string& key, const std::string& path,
                               bool non_empty) {
  const auto it = obj.find(key);
  if (it == obj.end()) return fail(error_kind::invalid_argument, "missing field '" + path + "'");
  if (!it->is_string())
    return fail(error_kind::invalid_argument,
                "field '" + path + "' must be a string, got " + type_name(*it));
  std::string s = trim(it->get<std::string>());
  if (non_empty && s.empty()) return fail(error_kind::invalid_argument, "field '" + path + "' is empty");
  return s;
}

result<std::string> get_category(const nlohmann::json& obj, const std::string& path) {
  auto c = get_string(obj, "category", path, true);
  if (!c) return tl::unexpected(c.error());
  if (!is_category(*c))
    return fail(error_kind::invalid_argument,
                "field '" + path + "': category '" + shorten(*c) + "' is not one of " + category_list());
  return c;
}

result<double> get_unit_number(const nlohmann::json& obj, const std::string& key, const std::string& path) {
  const auto it = obj.find(key);
  if (it == obj.end()) return fail(error_kind::invalid_argument, "missing field '" + path + "'");
  if (!it->is_number())
    return fail(error_kind::invalid_argument,
                "field '" + path + "' must be a number in [0, 1], got " + type_name(*it));
  const double v = it->get<double>();
  if (!std::isfinite(v) || v < 0.0 || v > 1.0)
    return fail(error_kind::invalid_argument,
                "field '" + path + "' must be in [0, 1], got " + it->dump());
  return v;
}

result<void> reject_unknown_keys(const nlohmann::json& obj, std::initializer_list<std::string_view> known,
                                 const std::string& where) {
  for (const auto& [k, v] : obj.items()) {
    if (std::find(known.begin(), known.end(), k) == known.end())
      return fail(error_kind::invalid_argument, "unexpected field '" + where + k + "'");
  }
  return {};
}

}  // namespace

bool is_category(const std::string& c) noexcept {
  return std::any_of(std::begin(categories), std::end(categories), [&](const char* k) { return c == k; });
}

nlohmann::json to_json(const identification& id) {
  nlohmann::json cands = nlohmann::json::array();
  for (const auto& c : id.candidates)
    cands.push_back({{"material", c.material}, {"category", c.category}, {"score", c.score}});
  nlohmann::json cites = nlohmann::json::array();
  for (const auto& c : id.citations) {
    cites.push_back({{"document", c.document},
                     {"chunk_id", c.chunk_id},
                     {"page", c.page ? nlohmann::json(*c.page) : nlohmann::json(nullptr)},
                     {"text", c.text}});
  }
  nlohmann::json j = {{"material", id.material},
                      {"category", id.category},
                      {"confidence", id.confidence},
                      {"candidates", std::move(cands)},
                      {"reasoning", id.reasoning},
                      {"citations", std::move(cites)},
                      {"backend", id.backend},
                      {"rag", id.rag},
                      {"warnings", id.warnings}};
  if (id.model) j["model"] = *id.model;
  if (id.thinking) j["thinking"] = *id.thinking;
  return j;
}

const nlohmann::json& answer_schema() {
  static const nlohmann::json schema = [] {
    const nlohmann::json unit_number = {{"type", "number"}, {"minimum", 0}, {"maximum", 1}};
    nlohmann::json candidate = {
        {"type", "object"},
        {"properties",
         {{"material", {{"type", "string"}}},
          {"category", {{"type", "string"}, {"enum", category_enum()}}},
          {"score", unit_number}}},
        {"required", {"material", "category", "score"}},
        {"additionalProperties", false}};
    return nlohmann::json{
        {"type", "object"},
        {"properties",
         {{"material", {{"type", "string"}}},
          {"category", {{"type", "string"}, {"enum", category_enum()}}},
          {"confidence", unit_number},
          {"candidates", {{"type", "array"}, {"items", std::move(candidate)}}},
          {"reasoning", {{"type", "array"}, {"items", {{"type", "string"}}}}},
          {"cited_chunk_ids", {{"type", "array"}, {"items", {{"type", "integer"}}}}}}},
        {"required", {"material", "category", "confidence", "candidates", "reasoning", "cited_chunk_ids"}},
        {"additionalProperties", false}};
  }();
  return schema;
}

result<identification> identification_from_answer(const nlohmann::json& answer,
                                                  const std::vector<long long>& allowed_chunk_ids) {
  if (!answer.is_object())
    return fail(error_kind::invalid_argument, "the answer must be a JSON object, got " + type_name(answer));
  if (auto r = reject_unknown_keys(answer, {"material", "category", "confidence", "candidates", "reasoning",
                                            "cited_chunk_ids"},
                                   "");
      !r)
    return tl::unexpected(r.error());

  identification id;
  id.backend.clear();  // the caller names the backend that answered

  auto material = get_string(answer, "material", "material", true);
  if (!material) return tl::unexpected(material.error());
  id.material = *material;
  auto category = get_category(answer, "category");
  if (!category) return tl::unexpected(category.error());
  id.category = *category;
  auto confidence = get_unit_number(answer, "confidence", "confidence");
  if (!confidence) return tl::unexpected(confidence.error());
  id.confidence = *confidence;

  const auto cands = answer.find("candidates");
  if (cands == answer.end()) return fail(error_kind::invalid_argument, "missing field 'candidates'");
  if (!cands->is_array())
    return fail(error_kind::invalid_argument, "field 'candidates' must be an array, got " + type_name(*cands));
  for (std::size_t i = 0; i < cands->size(); ++i) {
    const auto& c = (*cands)[i];
    const std::string path = "candidates[" + std::to_string(i) + "]";
    if (!c.is_object())
      return fail(error_kind::invalid_argument, "field '" + path + "' must be an object, got " + type_name(c));
    if (auto r = reject_unknown_keys(c, {"material", "category", "score"}, path + "."); !r)
      return tl::unexpected(r.error());
    auto m = get_string(c, "material", path + ".material", true);
    if (!m) return tl::unexpected(m.error());
    auto cat = get_category(c, path + ".category");
    if (!cat) return tl::unexpected(cat.error());
    auto s = get_unit_number(c, "score", path + ".score");
    if (!s) return tl::unexpected(s.error());
    id.candidates.push_back(candidate{*m, *cat, *s});
  }
  std::stable_sort(id.candidates.begin(), id.candidates.end(),
                   [](const candidate& a, const candidate& b) { return a.score > b.score; });

  const auto steps = answer.find("reasoning");
  if (steps == answer.end()) return fail(error_kind::invalid_argument, "missing field 'reasoning'");
  if (!steps->is_array())
    return fail(error_kind::invalid_argument, "field 'reasoning' must be an array, got " + type_name(*steps));
  for (std::size_t i = 0; i < steps->size(); ++i) {
    const auto& s = (*steps)[i];
    if (!s.is_string())
      return fail(error_kind::invalid_argument,
                  "field 'reasoning[" + std::to_string(i) + "]' must be a string, got " + type_name(s));
    std::string t = trim(s.get<std::string>());
    if (!t.empty()) id.reasoning.push_back(std::move(t));
  }

  const auto ids = answer.find("cited_chunk_ids");
  if (ids == answer.end()) return fail(error_kind::invalid_argument, "missing field 'cited_chunk_ids'");
  if (!ids->is_array())
    return fail(error_kind::invalid_argument,
                "field 'cited_chunk_ids' must be an array, got " + type_name(*ids));
  const std::set<long long> allowed(allowed_chunk_ids.begin(), allowed_chunk_ids.end());
  std::set<long long> seen;
  std::vector<long long> invented;
  for (std::size_t i = 0; i < ids->size(); ++i) {
    const auto& v = (*ids)[i];
    long long cid = 0;
    if (v.is_number_integer()) {
      cid = v.get<long long>();
    } else if (v.is_number_float() && std::isfinite(v.get<double>()) &&
               v.get<double>() == std::floor(v.get<double>()) && std::abs(v.get<double>()) < 9e15) {
      cid = static_cast<long long>(v.get<double>());  // 12.0 is an integer in JSON Schema
    } else {
      return fail(error_kind::invalid_argument,
                  "field 'cited_chunk_ids[" + std::to_string(i) + "]' must be an integer, got " + v.dump());
    }
    if (!seen.insert(cid).second) continue;
    if (allowed.count(cid) == 0) {
      invented.push_back(cid);
      continue;
    }
    // Only the id is known here; the caller fills document, page and text from its hits.
    citation c;
    c.chunk_id = cid;
    id.citations.push_back(std::move(c));
  }
  if (!invented.empty()) {
    std::string list;
    for (long long v : invented) list += (list.empty() ? "" : ", ") + std::to_string(v);
    id.warnings.push_back("the model cited chunk id(s) " + list +
                          " that were not among the retrieved chunks; dropped them");
  }
  return id;
}

}  // namespace llmaterial::rag
