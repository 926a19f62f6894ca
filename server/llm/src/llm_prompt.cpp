// The prompt the LLM reasoners see, its context budget, and the parsing of the final answer.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "llmaterial/llm/llm.hpp"

namespace llmaterial::llm {

namespace {

std::string num(double v) {
  char b[48];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

std::string yes_no(bool b) { return b ? "yes" : "no"; }

struct parameter_row {
  const char* key;
  const char* label;
  const char* unit;  // "" = dimensionless
  const std::optional<rag::measured_value>* value;
};

std::string interval_text(const rag::measured_value& v, const char* unit) {
  const std::string u = *unit ? std::string(" ") + unit : "";
  std::string s = num(v.value) + u;
  if (v.lo || v.hi) {
    s += " (68 % interval " + (v.lo ? num(*v.lo) : std::string("unbounded")) + " to " +
         (v.hi ? num(*v.hi) : std::string("unbounded above")) + u + ")";
  }
  return s;
}

std::string normalization_meaning(const std::string& n) {
  if (n == "geometry") return "the shape hint's conductor RCS was computed at the measured range (reliable)";
  if (n == "reference") return "a metal object of the same shape was measured as the reference (reliable)";
  if (n == "prca")
    return "no shape known: the peak cell is assumed to be a flat conductor facet filling the radar cell, so "
           "Γ_f and ε_r are rough (low confidence)";
  return "unknown mode";
}

std::string page_text(const rag::stored_chunk& c) {
  if (c.page_end > c.page_start) return "pp." + std::to_string(c.page_start) + "-" + std::to_string(c.page_end);
  return "p." + std::to_string(c.page_start);
}

std::string chunk_block(const rag::hit& h) {
  const auto& c = h.chunk;
  std::string s = "[chunk " + std::to_string(c.id) + "] (" + c.document + " " + page_text(c);
  if (!c.heading_path.empty()) s += ", " + c.heading_path;
  s += ") " + c.text;
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s + "\n\n";
}

std::string id_list(const std::vector<long long>& ids) {
  std::string s;
  for (long long id : ids) s += (s.empty() ? "" : ", ") + std::to_string(id);
  return s;
}

std::string categories_text() {
  std::string s;
  for (const char* c : rag::categories) s += (s.empty() ? "" : ", ") + std::string(c);
  return s;
}

std::string prefix_of(std::string_view text, std::size_t n = 120) {
  std::string s(text.substr(0, std::min(n, text.size())));
  for (char& ch : s)
    if (ch == '\n' || ch == '\r') ch = ' ';
  return text.size() > n ? s + "..." : s;
}

}  // namespace

int estimate_tokens(std::string_view text) {
  // Count code points, not bytes: ε, Γ and σ are two bytes each but usually one token.
  std::size_t cps = 0;
  for (unsigned char ch : text)
    if ((ch & 0xC0) != 0x80) ++cps;
  return static_cast<int>(std::ceil(static_cast<double>(cps) / 3.5));
}

std::string system_prompt() {
  return "You are an expert in radar-based material identification. A 60 GHz FMCW mmWave radar "
         "(TI IWR6843) measured one object; from its radar cross-section, the Fresnel reflection "
         "coefficient Γ_f and the relative permittivity ε_r inverted from Γ_f you decide what the object is "
         "made of, using the knowledge-base passages you are given.\n"
         "Rules:\n"
         "- Rely only on the measurement and the passages. Cite every passage you use by its id, written "
         "as [chunk 12]. Never cite an id that was not given to you.\n"
         "- Compare intervals, not just central values: a material fits when its permittivity range overlaps "
         "the measured 68 % interval. Weigh the quality flags: low SNR, clipping, near field, field-of-view "
         "edge, an incidence angle outside the model or the prca normalisation make the numbers less reliable.\n"
         "- A conductor-like target (ε_r undefined, Γ_f near 1) is a metal.\n"
         "- Be honest: when the evidence does not decide between materials, answer material \"unknown\" "
         "with category \"unknown\" and a low confidence. Do not guess a confident answer.\n"
         "- Categories: " +
         categories_text() + ".\n";
}

std::string user_prompt(const rag::measurement& m, std::span<const rag::hit> hits, bool rag) {
  std::ostringstream os;
  os << "## Measurement (value with its 68 % interval)\n";
  const parameter_row rows[] = {
      {"range_m", "range", "m", &m.range_m},
      {"velocity_mps", "radial velocity (positive = receding)", "m/s", &m.velocity_mps},
      {"angle_deg", "azimuth angle", "deg", &m.angle_deg},
      {"snr_db", "signal-to-noise ratio", "dB", &m.snr_db},
      {"rcs_m2", "radar cross-section σ", "m²", &m.rcs_m2},
      {"reflection_coefficient", "reflection coefficient ρ = σ / A_r (RCS per radar-cell area)", "",
       &m.reflection_coefficient},
      {"fresnel_coefficient", "Fresnel reflection coefficient Γ_f (field, 0..1; 1 = conductor)", "",
       &m.fresnel_coefficient},
      {"relative_permittivity", "relative permittivity ε_r", "", &m.relative_permittivity},
  };
  for (const auto& r : rows) {
    os << "- " << r.label << " [" << r.key << "]: ";
    if (*r.value) {
      os << interval_text(**r.value, r.unit);
    } else if (std::string_view(r.key) == "relative_permittivity" && m.conductor_like) {
      os << "undefined (the target is conductor-like)";
    } else {
      os << "not measured";
    }
    os << "\n";
  }
  os << "\n## Flags\n"
     << "- normalization: " << m.normalization << " — " << normalization_meaning(m.normalization) << "\n"
     << "- calibrated (metal-sphere RCS calibration): " << yes_no(m.calibrated)
     << (m.calibrated ? "" : " — the RCS is relative, not absolute") << "\n"
     << "- conductor_like: " << yes_no(m.conductor_like) << "\n"
     << "- low_snr: " << yes_no(m.low_snr) << "\n"
     << "- adc_clipping: " << yes_no(m.adc_clipping) << "\n"
     << "- fov_edge: " << yes_no(m.fov_edge) << "\n"
     << "- near_field: " << yes_no(m.near_field) << "\n"
     << "- incidence_outside_model: " << yes_no(m.incidence_outside_model) << "\n"
     << "- low_confidence: " << yes_no(m.low_confidence) << "\n"
     << "- incidence angle: " << num(m.incidence_deg) << " deg\n";
  os << "\n## Geometry\n";
  if (m.geometry.given() || (!m.geometry.json.is_null() && !m.geometry.json.empty())) {
    if (m.geometry.given()) os << "- shape hint: " << m.geometry.shape << "\n";
    if (!m.geometry.json.is_null()) os << "- geometry: " << m.geometry.json.dump() << "\n";
    if (m.geometry.hollow) os << "- " << (*m.geometry.hollow ? "hollow (a container with a thin wall)" : "solid body") << "\n";
  } else {
    os << "- none given (shape unknown)\n";
  }
  if (!m.notes.empty()) {
    os << "\n## Notes from the signal processing\n";
    for (const auto& n : m.notes) os << "- " << n << "\n";
  }
  os << "\n## Knowledge-base passages\n";
  if (!rag) {
    os << "None: retrieval is disabled for this run. Reason from physics alone and cite no chunk ids.\n";
  } else if (hits.empty()) {
    os << "None were retrieved. Reason from physics alone and cite no chunk ids.\n";
  } else {
    os << "Best match first; cite them by id.\n\n";
    for (const auto& h : hits) os << chunk_block(h);
  }
  const bool passages = rag && !hits.empty();
  os << "\n## Task\n"
        "Reason step by step: (1) state what the measured ε_r interval, Γ_f and RCS say and how far the flags "
        "let you trust them; "
     << (passages ? "(2) for each candidate material the passages describe, compare its values with the "
                    "measurement, citing the [chunk id] each value comes from; "
                  : "(2) say which material classes the physics allows (conductor or dielectric, low or high "
                    "permittivity); ")
     << "(3) name the best-fitting material and its category, the runners-up, and how confident you are — or "
        "say the evidence does not decide. After your reasoning you will be asked for the final answer as JSON.\n";
  return os.str();
}

llm_prompt build_prompt(const rag::measurement& m, std::span<const rag::hit> hits, bool rag, int num_ctx,
                        int reserve_tokens) {
  llm_prompt p;
  const std::string sys = system_prompt();
  std::size_t keep = rag ? hits.size() : 0;
  std::string user = user_prompt(m, hits.first(keep), rag);
  const int budget = num_ctx - reserve_tokens;
  int est = estimate_tokens(sys) + estimate_tokens(user) + 16;  // + chat-template overhead
  const int est_full = est;
  std::vector<long long> dropped;
  // Hits come best first, so the cheapest loss is the tail. Ollama would otherwise drop whole
  // earliest messages — the system prompt first (peers.md B.1) — without telling anyone.
  while (est > budget && keep > 0) {
    --keep;
    dropped.push_back(hits[keep].chunk.id);
    user = user_prompt(m, hits.first(keep), rag);
    est = estimate_tokens(sys) + estimate_tokens(user) + 16;
  }
  if (!dropped.empty()) {
    std::reverse(dropped.begin(), dropped.end());
    p.warnings.push_back("the prompt (~" + std::to_string(est_full) +
                         " tokens with all chunks) would not fit num_ctx " + std::to_string(num_ctx) +
                         " with " + std::to_string(reserve_tokens) + " tokens left for the answer; dropped the " +
                         std::to_string(dropped.size()) + " lowest-ranked chunk(s) " + id_list(dropped) +
                         " (raise num_ctx to keep them)");
  }
  if (est > budget) {
    p.warnings.push_back("the prompt (~" + std::to_string(est) + " tokens) exceeds num_ctx " +
                         std::to_string(num_ctx) + " minus " + std::to_string(reserve_tokens) +
                         " reserved for the answer even without chunks; the server may truncate it");
  }
  for (std::size_t i = 0; i < keep; ++i) p.chunk_ids.push_back(hits[i].chunk.id);
  p.messages = {{"system", sys}, {"user", std::move(user)}};
  p.estimated_tokens = est;
  return p;
}

std::string answer_instructions(const std::vector<long long>& chunk_ids) {
  std::string s =
      "Now give your final answer as one JSON object and nothing else (no prose, no code fences), with "
      "exactly these fields:\n"
      "- \"material\": the specific material (as the passages name it), or \"unknown\"\n"
      "- \"category\": one of " +
      categories_text() +
      "\n"
      "- \"confidence\": a number from 0 to 1\n"
      "- \"candidates\": up to 5 objects {\"material\", \"category\", \"score\" (0 to 1)}, best first\n"
      "- \"reasoning\": your reasoning as short numbered steps (\"1. ...\"), each citing the [chunk id] it uses\n"
      "- \"cited_chunk_ids\": the integer ids of the passages you used";
  s += chunk_ids.empty() ? " — none were given, so []\n" : ", only from: " + id_list(chunk_ids) + "\n";
  return s;
}

std::string retry_instructions(const std::string& problem, const std::vector<long long>& chunk_ids) {
  return "Your answer was not valid: " + problem +
         ". Reply again with only the corrected JSON object.\n" + answer_instructions(chunk_ids);
}

std::pair<std::string, std::string> split_think_tags(std::string_view text) {
  static constexpr std::string_view open = "<think>", close = "</think>";
  std::string answer, thinking;
  std::size_t pos = 0;
  // A template that opens <think> in the prompt leaves only the closing tag in the output.
  const auto first_open = text.find(open), first_close = text.find(close);
  if (first_close != std::string_view::npos && (first_open == std::string_view::npos || first_close < first_open)) {
    thinking.append(text.substr(0, first_close));
    pos = first_close + close.size();
  }
  while (pos < text.size()) {
    const auto o = text.find(open, pos);
    if (o == std::string_view::npos) {
      answer.append(text.substr(pos));
      break;
    }
    answer.append(text.substr(pos, o - pos));
    const auto c = text.find(close, o + open.size());
    if (c == std::string_view::npos) {  // unterminated: the model was cut off while thinking
      thinking.append(text.substr(o + open.size()));
      break;
    }
    if (!thinking.empty()) thinking += "\n";
    thinking.append(text.substr(o + open.size(), c - o - open.size()));
    pos = c + close.size();
  }
  const auto trim = [](std::string s) {
    const auto b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos) return std::string();
    return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
  };
  return {trim(answer), trim(thinking)};
}

tl::expected<nlohmann::json, std::string> parse_answer_json(std::string_view text) {
  const std::string answer = split_think_tags(text).first;
  if (answer.empty()) return tl::unexpected(std::string("the answer is empty"));
  const auto b = answer.find('{');
  if (b == std::string::npos) return tl::unexpected("the answer holds no JSON object: '" + prefix_of(answer) + "'");
  const auto e = answer.rfind('}');
  // Without a closing brace the object was cut off; parsing it anyway yields the precise error.
  const std::string body = e != std::string::npos && e > b ? answer.substr(b, e - b + 1) : answer.substr(b);
  try {
    return nlohmann::json::parse(body);
  } catch (const nlohmann::json::parse_error& ex) {
    return tl::unexpected("the answer is not valid JSON (" + std::string(ex.what()) + "): '" + prefix_of(body) +
                          "'");
  }
}

void think_splitter::feed(std::string_view piece, const std::function<void(std::string_view, std::string_view)>& emit) {
  std::string buf = held_ + std::string(piece);
  held_.clear();
  std::size_t i = 0;
  while (i < buf.size()) {
    const std::string_view tag = inside_ ? "</think>" : "<think>";
    const auto lt = buf.find('<', i);
    if (lt == std::string::npos) {
      emit(inside_ ? "thinking" : "answer", std::string_view(buf).substr(i));
      return;
    }
    if (lt > i) emit(inside_ ? "thinking" : "answer", std::string_view(buf).substr(i, lt - i));
    const std::string_view rest = std::string_view(buf).substr(lt);
    if (rest.size() < tag.size() && tag.substr(0, rest.size()) == rest) {
      held_ = std::string(rest);  // maybe the start of a tag: wait for the next piece
      return;
    }
    if (rest.substr(0, tag.size()) == tag) {
      inside_ = !inside_;
      i = lt + tag.size();
    } else {
      emit(inside_ ? "thinking" : "answer", "<");
      i = lt + 1;
    }
  }
}

void think_splitter::finish(const std::function<void(std::string_view, std::string_view)>& emit) {
  if (!held_.empty()) emit(inside_ ? "thinking" : "answer", held_);
  held_.clear();
  inside_ = false;  // the next pass starts outside a tag
}

}  // namespace llmaterial::llm
