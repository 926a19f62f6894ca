// Words for fact extraction (fact_extraction_internal.hpp): those that never name a material,
// category words (fact_extraction.hpp category_from_text), material names and their grouping
// keys (material_key), and cue phrases (uncertain, a wall of stated thickness).
#include "fact_extraction_internal.hpp"

#include <algorithm>
#include <string>

namespace llmaterial::rag::detail {

namespace {

constexpr std::string_view reject_words[] = {
    "measured", "measurement", "measurements", "reading", "readings", "value", "values", "radar", "target",
    "targets", "object", "objects", "model", "models", "table", "tables", "wall", "walls", "inversion", "it",
    "its", "this", "that", "these", "those", "they", "them", "which", "what", "pipeline", "result", "results",
    "material", "materials", "dielectric", "dielectrics", "body", "bodies", "document", "documents", "source",
    "sources", "data", "example", "examples", "layer", "layers", "surface", "surfaces", "equation", "formula",
    "sensor", "signal", "interval", "candidate", "candidates", "something", "anything", "everything", "one",
    "each", "every", "any", "none", "there", "here", "we", "you", "he", "she", "number", "numbers", "range",
    "permittivity", "reflection", "coefficient", "parameter", "parameters", "frequency", "wavelength",
    "category", "categories", "class", "classes", "kind", "type", "other", "others", "such", "slab", "shell",
    "resonance", "calibration", "vendor", "eps", "eps_r", "eps_app", "gamma_f"};

struct category_word {
  std::string_view word;
  std::string_view category;
};

constexpr category_word category_words[] = {
    {"metal", "metal"},         {"metals", "metal"},         {"metallic", "metal"},
    {"glass", "glass"},         {"glasses", "glass"},        {"glassware", "glass"},
    {"ceramic", "ceramic"},     {"ceramics", "ceramic"},     {"plastic", "plastic"},
    {"plastics", "plastic"},    {"polymer", "plastic"},      {"polymers", "plastic"},
    {"thermoplastic", "plastic"}, {"thermoset", "plastic"},  {"elastomer", "plastic"},
    {"rubber", "plastic"},      {"wood", "wood"},            {"woods", "wood"},
    {"wooden", "wood"},         {"timber", "wood"},          {"paper", "paper"},
    {"papers", "paper"},        {"paperboard", "paper"},     {"liquid", "liquid"},
    {"liquids", "liquid"},      {"fluid", "liquid"},         {"fluids", "liquid"},
    {"biological", "biological"}, {"tissue", "biological"},  {"tissues", "biological"},
    {"mineral", "mineral"},     {"minerals", "mineral"},     {"stone", "mineral"},
    {"stones", "mineral"},      {"masonry", "mineral"},      {"rock", "mineral"},
    {"rocks", "mineral"},       {"foam", "foam"},            {"foams", "foam"},
    {"foamed", "foam"},
};

}  // namespace

bool is_reject_word(std::string_view w) {
  return std::find(std::begin(reject_words), std::end(reject_words), w) != std::end(reject_words);
}

// Whether a category word at [.., e) ends its noun phrase ("X is a dense ceramic, ...", "... a
// ceramic used for ...", "... a ceramic valued for ...") rather than qualifying a following noun
// ("a glass fibre composite", "a ceramic tile"): punctuation or the sentence's end, a preposition
// or conjunction, or a participle (a word ending in -ed) or adverb (-ly) after it.
bool category_word_ends_noun_phrase(std::string_view lower, std::size_t e, std::size_t end) {
  if (e >= end) return true;
  const char c = lower[e];
  if (c == ',' || c == ')' || c == ';' || c == ':' || c == '.') return true;
  if (c != ' ') return false;
  std::size_t w = e + 1, w1 = w;
  while (w1 < end && is_alpha(lower[w1])) ++w1;
  const std::string_view next = lower.substr(w, w1 - w);
  static constexpr std::string_view words[] = {"with", "that", "which", "whose", "for", "of", "in", "and", "but",
                                               "or", "at", "from", "by", "is", "has", "used", "suitable", "known", "made"};
  for (std::string_view x : words)
    if (next == x) return true;
  auto ends_with = [&](std::string_view suf) {
    return next.size() >= suf.size() + 2 && next.substr(next.size() - suf.size()) == suf;
  };
  return ends_with("ed") || ends_with("ly");
}

std::string_view category_of_word(std::string_view w) {
  for (const auto& c : category_words)
    if (c.word == w) return c.category;
  // compounds ending in a category word: plywood, hardwood, softwood, fibreglass
  if (w.size() > 4 && w.substr(w.size() - 4) == "wood") return "wood";
  if (w.size() > 5 && w.substr(w.size() - 5) == "glass") return "glass";
  return {};
}

bool marks_uncertain(std::string_view lower) {
  return has_word(lower, "recall") || contains(lower, "uncertain") || contains(lower, "unverified") ||
         has_word(lower, "verify") || has_word(lower, "provisional") || contains(lower, "?");
}

bool mentions_thickness(std::string_view lower) {
  for (std::size_t i = 0; i < lower.size(); ++i) {
    if (!number_can_start(lower, i)) continue;
    auto n = read_number(lower, i);
    if (!n) continue;
    std::size_t j = n->end;
    // also "0.6-1.0 mm"
    if (j < lower.size() && lower[j] == '-')
      if (auto n2 = read_number(lower, j + 1)) j = n2->end;
    while (j < lower.size() && lower[j] == ' ') ++j;
    if ((lower.compare(j, 2, "mm") == 0 || lower.compare(j, 2, "um") == 0) &&
        (j + 2 >= lower.size() || !is_word(lower[j + 2])))
      return true;
    i = n->end;
  }
  return false;
}

bool names_a_wall(std::string_view lower) {
  return (has_word(lower, "wall") || has_word(lower, "walls") || has_word(lower, "slab") || has_word(lower, "shell") ||
          has_word(lower, "layer") || has_word(lower, "film") || has_word(lower, "coating") ||
          has_word(lower, "sheet")) &&
         mentions_thickness(lower);
}

// The part of a name worth showing: parentheticals and what follows a comma removed.
std::string clean_name(std::string_view name) {
  std::string out;
  int depth = 0;
  for (char c : name) {
    if (c == '(' || c == '[') {
      ++depth;
      continue;
    }
    if (c == ')' || c == ']') {
      if (depth > 0) --depth;
      continue;
    }
    if (depth == 0) {
      if (c == ',' || c == ';') break;
      out.push_back(c);
    }
  }
  std::string_view t = trim(out);
  // collapse double spaces
  std::string r;
  for (char c : t) {
    if (c == ' ' && !r.empty() && r.back() == ' ') continue;
    r.push_back(c);
  }
  return r;
}

// A category named by a material's own name ("soda-lime glass", "plywood"); "mineral" is left out
// because "mineral oil" and "mineral wool" are not minerals.
std::string category_from_name(std::string_view name) {
  std::string c = category_from_text(name);
  if (c == "mineral") c.clear();
  return c;
}

std::string heading_category(std::string_view heading_lower) {
  const std::size_t p = heading_lower.rfind(" > ");
  std::string_view last = p == std::string_view::npos ? heading_lower : heading_lower.substr(p + 3);
  return category_from_text(last);
}

std::string category_from_text(std::string_view text) {
  std::string lower(text);
  for (char& c : lower)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  std::string found;
  for (auto w : words_of(lower)) {
    // "soda-lime" → look at hyphen parts too
    std::string_view cat = category_of_word(w);
    if (cat.empty()) {
      const std::size_t dash = w.rfind('-');
      if (dash != std::string_view::npos) cat = category_of_word(w.substr(dash + 1));
    }
    if (cat.empty()) continue;
    if (found.empty()) found = std::string(cat);
    else if (found != cat) return {};
  }
  return found;
}

std::string material_key(std::string_view name) {
  const folded f = fold(name);
  std::string k = clean_name(f.lower);
  for (std::string_view art : {"the ", "a ", "an ", "both ", "all ", "most ", "typical ", "generic "})
    if (k.rfind(art, 0) == 0) k = k.substr(art.size());
  while (!k.empty() && (k.back() == '.' || k.back() == ':' || k.back() == ' ' || k.back() == '*')) k.pop_back();
  while (!k.empty() && (k.front() == '*' || k.front() == ' ' || k.front() == '-')) k.erase(k.begin());
  return k;
}

}  // namespace llmaterial::rag::detail
