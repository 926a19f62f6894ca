// Reading material facts out of retrieved text (fact_extraction.hpp).
//
// Hand-written scanners, no std::regex: the reasoner runs this on every identification and it
// must stay well under a millisecond per chunk. The text is first folded into an ASCII-ish form
// (ε → "eps", – → "-", ≈ → "~", ± → "+/-", subscript digits → digits, ...) kept twice, as written
// and lower-cased, with identical byte positions so that names keep their spelling.
#include "fact_extraction.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>

namespace llmaterial::rag::detail {
namespace {

// ------------------------------------------------------------------------------------------
// Text folding

struct folded {
  std::string plain;              // as written, Unicode folded to ASCII-ish tokens
  std::string lower;              // same, lower-cased ASCII (same length and positions)
  std::vector<std::size_t> src;   // byte of the original text each byte of `plain` came from (+ end)
  std::string_view original;      // the text as given (for quoting evidence verbatim)

  // The original text behind plain[b, e).
  std::string_view quote(std::size_t b, std::size_t e) const {
    b = std::min(b, plain.size());
    e = std::min(std::max(e, b), plain.size());
    const std::size_t ob = src[b], oe = e < src.size() ? src[e] : original.size();
    return original.substr(ob, oe > ob ? oe - ob : 0);
  }
  // The byte of the original text that plain[b] came from.
  std::size_t origin(std::size_t b) const { return src[std::min(b, plain.size())]; }
};

struct fold_rule {
  const char* utf8;
  const char* ascii;
};

// Longest sequences first is not needed: every entry is a complete UTF-8 code point.
constexpr fold_rule fold_rules[] = {
    {"\xCE\xB5", "eps"},     {"\xCF\xB5", "eps"},    {"\xE2\x80\xB2", "'"},   {"\xE2\x80\xB3", "''"},
    {"\xE2\x80\x98", "'"},   {"\xE2\x80\x99", "'"},  {"\xE2\x80\x9C", "\""},  {"\xE2\x80\x9D", "\""},
    {"\xE2\x80\x93", "-"},   {"\xE2\x80\x94", "-"},  {"\xE2\x88\x92", "-"},   {"\xE2\x80\x90", "-"},
    {"\xE2\x80\x91", "-"},   {"\xC2\xB1", "+/-"},    {"\xE2\x89\x88", "~"},   {"\xE2\x88\xBC", "~"},
    {"\xE2\x89\x83", "~"},   {"\xE2\x89\xA4", "<="}, {"\xE2\x89\xA5", ">="},  {"\xE2\x86\x92", "->"},
    {"\xE2\x87\x92", "->"},  {"\xCE\xB4", "delta"},  {"\xCF\x81", "rho"},     {"\xCE\x93", "Gamma"},
    {"\xCF\x83", "sigma"},   {"\xC2\xB5", "u"},      {"\xCE\xBC", "u"},       {"\xC2\xB0", "deg"},
    {"\xC2\xB7", "*"},       {"\xC3\x97", "x"},      {"\xE2\x88\x9A", "sqrt"}, {"\xE2\x88\x9E", "inf"},
    {"\xC2\xA0", " "},       {"\xE2\x80\x89", " "},  {"\xE2\x80\xAF", " "},   {"\xE2\x80\x8A", " "},
    {"\xE2\x82\x80", "0"},   {"\xE2\x82\x81", "1"},  {"\xE2\x82\x82", "2"},   {"\xE2\x82\x83", "3"},
    {"\xE2\x82\x84", "4"},   {"\xE2\x82\x85", "5"},  {"\xE2\x82\x86", "6"},   {"\xE2\x82\x87", "7"},
    {"\xE2\x82\x88", "8"},   {"\xE2\x82\x89", "9"},  {"\xC2\xB2", "^2"},      {"\xC2\xB3", "^3"},
    {"\xE2\x81\xBB", "^-"},  {"\xE2\x81\xB4", "^4"}, {"\xE2\x81\xB5", "^5"},  {"\xE2\x81\xB7", "^7"},
};

folded fold(std::string_view in) {
  folded f;
  f.original = in;
  f.plain.reserve(in.size() + 16);
  f.src.reserve(in.size() + 17);
  for (std::size_t i = 0; i < in.size();) {
    const unsigned char c = static_cast<unsigned char>(in[i]);
    if (c == '*' && i + 1 < in.size() && in[i + 1] == '*') {  // Markdown bold
      i += 2;
      continue;
    }
    if (c == '`') {
      ++i;
      continue;
    }
    if (c >= 0x80) {
      bool done = false;
      for (const auto& r : fold_rules) {
        const std::size_t n = std::strlen(r.utf8);
        if (in.compare(i, n, r.utf8) == 0) {
          f.plain += r.ascii;
          f.src.insert(f.src.end(), std::strlen(r.ascii), i);
          i += n;
          done = true;
          break;
        }
      }
      if (done) continue;
    }
    f.plain.push_back(static_cast<char>(c == '\t' || c == '\r' ? ' ' : c));
    f.src.push_back(i);
    ++i;
  }
  f.src.push_back(in.size());
  f.lower = f.plain;
  for (char& ch : f.lower)
    if (ch >= 'A' && ch <= 'Z') ch = static_cast<char>(ch - 'A' + 'a');
  return f;
}

bool is_alpha(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
bool is_digit(char c) { return c >= '0' && c <= '9'; }
bool is_word(char c) { return is_alpha(c) || is_digit(c) || c == '_' || static_cast<unsigned char>(c) >= 0x80; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\n')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\n')) s.remove_suffix(1);
  return s;
}

bool contains(std::string_view hay, std::string_view needle) { return hay.find(needle) != std::string_view::npos; }

// Whole-word search in lower-case text.
std::size_t find_word(std::string_view s, std::string_view w, std::size_t from = 0) {
  for (std::size_t p = s.find(w, from); p != std::string_view::npos; p = s.find(w, p + 1)) {
    const bool left = p == 0 || !is_word(s[p - 1]);
    const bool right = p + w.size() >= s.size() || !is_word(s[p + w.size()]);
    if (left && right) return p;
  }
  return std::string_view::npos;
}

bool has_word(std::string_view s, std::string_view w) { return find_word(s, w) != std::string_view::npos; }

std::vector<std::string_view> words_of(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && !is_word(s[i]) && s[i] != '-' && s[i] != '\'') ++i;
    std::size_t j = i;
    while (j < s.size() && (is_word(s[j]) || s[j] == '-' || s[j] == '\'')) ++j;
    if (j > i) out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

std::string shorten(std::string_view s, std::size_t n) {
  s = trim(s);
  if (s.size() <= n) return std::string(s);
  std::size_t cut = n;
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;  // UTF-8 boundary
  return std::string(s.substr(0, cut)) + "...";
}

// ------------------------------------------------------------------------------------------
// Numbers

bool unit_follows(std::string_view s, std::size_t pos) {
  std::size_t i = pos;
  while (i < s.size() && s[i] == ' ') ++i;
  if (i < s.size() && s[i] == '%') return true;
  std::size_t j = i;
  while (j < s.size() && (is_alpha(s[j]) || s[j] == '/' || s[j] == '^' || is_digit(s[j]))) {
    if (is_digit(s[j]) && j == i) break;
    ++j;
  }
  std::string_view u = s.substr(i, j - i);
  while (!u.empty() && (u.back() == '/' || u.back() == '^')) u.remove_suffix(1);
  static constexpr std::string_view units[] = {
      "ghz", "mhz", "khz", "hz", "thz", "deg", "degc", "degf", "mm", "cm", "um", "nm", "m", "km", "s/m",
      "ms/m", "db", "dbsm", "dbi", "dbm", "dbfs", "ms", "us", "ns", "s", "m^2", "m2", "m/s", "w", "mw",
      "kg", "g", "msps", "mhz/us"};
  return std::find(std::begin(units), std::end(units), u) != std::end(units);
}

struct number_token {
  double value = 0;
  std::size_t begin = 0, end = 0;
};

// A number starting exactly at `i` ("3", "2.05", ".5", "-10", "1.5e-4", "3.7e7", "2.5x10^-4").
std::optional<number_token> read_number(std::string_view s, std::size_t i) {
  const std::size_t begin = i;
  if (i < s.size() && s[i] == '-') ++i;
  const std::size_t digits_begin = i;
  while (i < s.size() && is_digit(s[i])) ++i;
  if (i < s.size() && s[i] == '.' && i + 1 < s.size() && is_digit(s[i + 1])) {
    ++i;
    while (i < s.size() && is_digit(s[i])) ++i;
  }
  if (i == digits_begin || (i == digits_begin + 1 && s[digits_begin] == '.')) return std::nullopt;
  std::string buf(s.substr(begin, i - begin));
  // exponent: e-4, e+07, e7 (but not "eps")
  if (i + 1 < s.size() && s[i] == 'e' &&
      (is_digit(s[i + 1]) || ((s[i + 1] == '-' || s[i + 1] == '+') && i + 2 < s.size() && is_digit(s[i + 2])))) {
    std::size_t k = i + 1;
    if (s[k] == '-' || s[k] == '+') ++k;
    while (k < s.size() && is_digit(s[k])) ++k;
    if (k >= s.size() || !is_alpha(s[k])) {
      buf += std::string(s.substr(i, k - i));
      i = k;
    }
  }
  double v = std::strtod(buf.c_str(), nullptr);
  // "x10^-4" / "*10^-4"
  {
    std::size_t k = i;
    while (k < s.size() && s[k] == ' ') ++k;
    if (k + 4 < s.size() && (s[k] == 'x' || s[k] == '*')) {
      std::size_t m = k + 1;
      while (m < s.size() && s[m] == ' ') ++m;
      if (s.compare(m, 3, "10^") == 0) {
        m += 3;
        const std::size_t e0 = m;
        if (m < s.size() && s[m] == '-') ++m;
        while (m < s.size() && is_digit(s[m])) ++m;
        if (m > e0) {
          v *= std::pow(10.0, std::strtod(std::string(s.substr(e0, m - e0)).c_str(), nullptr));
          i = m;
        }
      }
    }
  }
  if (!std::isfinite(v)) return std::nullopt;
  return number_token{v, begin, i};
}

// Can a number start at i (not inside a word like "p.2040", "pet2", "iso-9001")?
bool number_can_start(std::string_view s, std::size_t i) {
  if (i >= s.size()) return false;
  const bool digit_start = is_digit(s[i]) || (s[i] == '.' && i + 1 < s.size() && is_digit(s[i + 1]));
  const bool minus_start = s[i] == '-' && i + 1 < s.size() && is_digit(s[i + 1]);
  if (!digit_start && !minus_start) return false;
  if (i == 0) return true;
  const char p = s[i - 1];
  if (minus_start) return p == ' ' || p == '(' || p == '~' || p == '=' || p == ':' || p == '[';
  return !(is_alpha(p) || p == '.' || p == '_' || is_digit(p) || p == '^' || (p == '-' && i >= 2 && is_alpha(s[i - 2])));
}

struct parsed_value {
  value_range range;
  std::optional<double> imag;  // "10.9 - j19.7"
  std::size_t begin = 0, end = 0;
};

// The value (single, range "a-b" / "a to b" / "between a and b", "c +/- d", or complex
// "a - jb") whose first number starts exactly at `i`.
std::optional<parsed_value> value_at(std::string_view s, std::size_t i, bool allow_units) {
  auto n1 = read_number(s, i);
  if (!n1) return std::nullopt;
  parsed_value out;
  out.begin = n1->begin;
  out.range = {n1->value, n1->value};
  out.end = n1->end;
  std::size_t j = n1->end;
  while (j < s.size() && s[j] == ' ') ++j;
  const bool between = i >= 8 && s.substr(i >= 9 ? i - 9 : 0, 9).find("between") != std::string_view::npos;
  auto second_number = [&](std::size_t k) -> std::optional<number_token> {
    while (k < s.size() && s[k] == ' ') ++k;
    if (k < s.size() && s[k] == '~') ++k;
    while (k < s.size() && s[k] == ' ') ++k;
    if (k < s.size() && s[k] == '-') return std::nullopt;  // "5 - -3" is not a range
    return read_number(s, k);
  };
  if (s.compare(j, 3, "+/-") == 0) {
    if (auto d = second_number(j + 3); d && d->value >= 0) {
      out.range = {n1->value - d->value, n1->value + d->value};
      out.end = d->end;
    }
  } else if (j < s.size() && (s[j] == '-' || s[j] == '+')) {
    std::size_t k = j + 1;
    while (k < s.size() && s[k] == ' ') ++k;
    if (k < s.size() && s[k] == 'j') {  // complex: a - jb
      if (auto im = read_number(s, k + 1)) {
        out.imag = im->value;
        out.end = im->end;
      }
    } else if (s[j] == '-') {
      if (auto n2 = second_number(j + 1); n2 && n2->value > n1->value) {
        out.range = {n1->value, n2->value};
        out.end = n2->end;
      }
    }
  } else if (s.compare(j, 2, "to") == 0 && (j + 2 >= s.size() || !is_word(s[j + 2]))) {
    if (auto n2 = second_number(j + 2); n2 && n2->value > n1->value) {
      out.range = {n1->value, n2->value};
      out.end = n2->end;
    }
  } else if (between && s.compare(j, 3, "and") == 0) {
    if (auto n2 = second_number(j + 3); n2 && n2->value > n1->value) {
      out.range = {n1->value, n2->value};
      out.end = n2->end;
    }
  } else if (j < s.size() && s[j] == 'j' && n1->end == j) {
    return std::nullopt;  // "j19.7" handled by the caller's complex form
  }
  if (!allow_units && unit_follows(s, out.end)) return std::nullopt;
  // "< 0.001", "below 0.001": an upper bound.
  std::size_t b = out.begin;
  while (b > 0 && s[b - 1] == ' ') --b;
  if ((b >= 1 && s[b - 1] == '<') || (b >= 5 && s.substr(b - 5, 5) == "below") ||
      (b >= 5 && s.substr(b - 5, 5) == "under")) {
    out.range.lo = 0;
  }
  return out;
}

// The first acceptable value in [begin, end).
std::optional<parsed_value> scan_value(std::string_view s, std::size_t begin, std::size_t end, bool allow_units) {
  end = std::min(end, s.size());
  for (std::size_t i = begin; i < end; ++i) {
    if (!number_can_start(s, i)) continue;
    if (auto v = value_at(s.substr(0, end), i, allow_units)) return v;
    // skip the rest of this number
    auto n = read_number(s, i);
    if (n) i = n->end;
  }
  return std::nullopt;
}

// ------------------------------------------------------------------------------------------
// Words that never name a material, categories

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

bool is_reject_word(std::string_view w) {
  return std::find(std::begin(reject_words), std::end(reject_words), w) != std::end(reject_words);
}

constexpr std::string_view lead_words[] = {
    "in", "at", "for", "with", "on", "by", "from", "unlike", "like", "as", "however", "thus", "so", "also",
    "therefore", "typically", "usually", "general", "whereas", "while", "but", "if", "when", "because",
    "although", "since", "where", "then"};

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

// ------------------------------------------------------------------------------------------
// Facts from a table

enum class column_role {
  none, not_material, material, category, eps, apparent, eps_imag, loss, rho, gamma, conductivity, wall, diameter,
  height, wall_material, frequency, source, notes
};

column_role role_of_header(std::string_view h) {
  h = trim(h);
  if (contains(h, "wall material")) return column_role::wall_material;
  if (contains(h, "thickness") || (contains(h, "wall") && contains(h, "mm"))) return column_role::wall;
  if (contains(h, "diameter")) return column_role::diameter;
  if (contains(h, "height")) return column_role::height;
  if (contains(h, "categor") || h == "class" || h == "cat." || h == "cat") return column_role::category;
  if (contains(h, "apparent") || contains(h, "eps_app")) return column_role::apparent;
  if (contains(h, "eps''") || contains(h, "imag") || contains(h, "loss factor")) return column_role::eps_imag;
  if (contains(h, "loss") || contains(h, "tan delta") || contains(h, "tan d")) return column_role::loss;
  if (contains(h, "conductivity") || h == "sigma" || contains(h, "sigma (s/m)")) return column_role::conductivity;
  // ρ in dB, 1 − ρ, differences: not a reflection coefficient
  const bool derived = contains(h, "db") || contains(h, "1 -") || contains(h, "1-") || contains(h, "delta") ||
                       contains(h, "diff") || contains(h, "error") || contains(h, "ratio");
  if ((contains(h, "gamma") || contains(h, "fresnel")) && !derived) return column_role::gamma;
  if ((contains(h, "rho") || contains(h, "reflection") || contains(h, "reflectance") || contains(h, "reflectivity")) &&
      !derived)
    return column_role::rho;
  if (derived && (contains(h, "rho") || contains(h, "gamma") || contains(h, "reflect"))) return column_role::not_material;
  if (h == "f" || h.rfind("f (", 0) == 0 || contains(h, "frequency") || contains(h, "f (ghz)")) return column_role::frequency;
  if (contains(h, "permittivity") || contains(h, "dielectric constant") || contains(h, "epsilon") ||
      contains(h, "eps"))
    return column_role::eps;
  if (contains(h, "material") || contains(h, "substance") || contains(h, "medium") || h == "name" ||
      contains(h, "container") || contains(h, "object") || contains(h, "tissue") || h == "item")
    return column_role::material;
  if (contains(h, "source") || contains(h, "reference") || contains(h, "prov")) return column_role::source;
  if (h == "model" || h == "quantity" || h == "parameter" || h == "symbol" || h == "key" || h == "id" || h == "t" ||
      contains(h, "formula") || contains(h, "equation"))
    return column_role::not_material;
  if (contains(h, "note") || contains(h, "comment") || contains(h, "remark")) return column_role::notes;
  return column_role::none;
}

std::vector<std::string_view> split_cells(std::string_view line) {
  line = trim(line);
  if (!line.empty() && line.front() == '|') line.remove_prefix(1);
  if (!line.empty() && line.back() == '|') line.remove_suffix(1);
  std::vector<std::string_view> cells;
  std::size_t start = 0;
  for (std::size_t i = 0; i <= line.size(); ++i) {
    if (i == line.size() || (line[i] == '|' && (i == 0 || line[i - 1] != '\\'))) {
      cells.push_back(trim(line.substr(start, i - start)));
      start = i + 1;
    }
  }
  return cells;
}

bool is_separator_row(const std::vector<std::string_view>& cells) {
  if (cells.empty()) return false;
  for (auto c : cells) {
    if (c.empty()) return false;
    for (char ch : c)
      if (ch != '-' && ch != ':' && ch != ' ') return false;
  }
  return true;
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

// "tan delta 0.01-0.04", "eps'' 19.7" inside a loss cell.
std::optional<value_range> value_after_marker(std::string_view lower, std::string_view marker) {
  const std::size_t p = lower.find(marker);
  if (p == std::string_view::npos) return std::nullopt;
  std::size_t i = p + marker.size();
  const std::size_t limit = std::min(lower.size(), i + 24);
  while (i < limit && (lower[i] == ' ' || lower[i] == '=' || lower[i] == '~' || lower[i] == ':' || lower[i] == '(' ||
                       lower[i] == '\'' || lower[i] == '"'))
    ++i;
  if (lower.compare(i, 5, "about") == 0) i += 5;
  while (i < limit && lower[i] == ' ') ++i;
  if (!number_can_start(lower, i) && !(i < lower.size() && is_digit(lower[i]))) return std::nullopt;
  if (auto v = value_at(lower, i, true)) return v->range;
  return std::nullopt;
}

std::optional<value_range> conductivity_in(std::string_view lower) {
  // a number followed by "s/m"
  for (std::size_t i = 0; i < lower.size(); ++i) {
    if (!number_can_start(lower, i)) continue;
    auto n = read_number(lower, i);
    if (!n) continue;
    std::size_t j = n->end;
    while (j < lower.size() && lower[j] == ' ') ++j;
    if (lower.compare(j, 3, "s/m") == 0) return value_range{n->value, n->value};
    i = n->end;
  }
  return std::nullopt;
}

bool says_conductor(std::string_view lower) {
  return has_word(lower, "conductor") || has_word(lower, "pec") || has_word(lower, "inf") ||
         has_word(lower, "metal") || has_word(lower, "metallic");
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

bool has_year(std::string_view s) {
  for (std::size_t i = 0; i + 4 <= s.size(); ++i) {
    if (!(s[i] == '1' || s[i] == '2') || !is_digit(s[i + 1]) || !is_digit(s[i + 2]) || !is_digit(s[i + 3])) continue;
    const bool left = i == 0 || !is_word(s[i - 1]);
    const bool right = i + 4 == s.size() || !is_digit(s[i + 4]);
    const int y = (s[i] - '0') * 1000 + (s[i + 1] - '0') * 100 + (s[i + 2] - '0') * 10 + (s[i + 3] - '0');
    if (left && right && y >= 1900 && y <= 2099) return true;
  }
  return false;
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

void parse_table(const folded& f, const std::vector<std::pair<std::size_t, std::size_t>>& lines,
                 const std::string& context_category, std::size_t hit_index, std::vector<material_fact>& out) {
  if (lines.size() < 3) return;
  auto line_of = [&](const std::string& s, std::size_t k) {
    return std::string_view(s).substr(lines[k].first, lines[k].second - lines[k].first);
  };
  const auto header_lower = split_cells(line_of(f.lower, 0));
  if (!is_separator_row(split_cells(line_of(f.lower, 1)))) return;
  std::vector<column_role> roles(header_lower.size(), column_role::none);
  int material_col = -1;
  bool has_value_col = false, has_wall = false;
  std::string wall_header, diameter_header, height_header;
  for (std::size_t c = 0; c < header_lower.size(); ++c) {
    roles[c] = role_of_header(header_lower[c]);
    if (roles[c] == column_role::material && material_col < 0) material_col = static_cast<int>(c);
    if (roles[c] == column_role::eps || roles[c] == column_role::apparent || roles[c] == column_role::rho ||
        roles[c] == column_role::gamma || roles[c] == column_role::conductivity || roles[c] == column_role::category)
      has_value_col = true;
    if (roles[c] == column_role::wall) {
      has_wall = true;
      wall_header = std::string(header_lower[c]);
    }
    if (roles[c] == column_role::diameter) diameter_header = std::string(header_lower[c]);
    if (roles[c] == column_role::height) height_header = std::string(header_lower[c]);
  }
  // No header names the material: the first column does, unless it holds the values itself.
  if (material_col < 0 && !roles.empty() && roles[0] == column_role::none) {
    material_col = 0;
    roles[0] = column_role::material;
  }
  if (material_col < 0 || (!has_value_col && !has_wall)) return;
  const bool first_col_is_wall = contains(header_lower[static_cast<std::size_t>(material_col)], "wall") ||
                                 contains(header_lower[static_cast<std::size_t>(material_col)], "slab") ||
                                 contains(header_lower[static_cast<std::size_t>(material_col)], "layer");

  auto length_scale = [](const std::string& header, double default_scale) {
    // to the unit of the field (mm for walls, cm for sizes)
    if (contains(header, "(um)")) return default_scale * 1e-3;
    if (contains(header, "(mm)")) return default_scale;
    if (contains(header, "(cm)")) return default_scale * 10.0;
    if (contains(header, "(m)")) return default_scale * 1000.0;
    return 1.0;
  };
  const double wall_scale = wall_header.empty() ? 1.0 : length_scale(wall_header, 1.0);  // → mm
  const double dia_scale = diameter_header.empty() ? 1.0 : length_scale(diameter_header, 0.1);  // → cm
  const double hgt_scale = height_header.empty() ? 1.0 : length_scale(height_header, 0.1);

  for (std::size_t k = 2; k < lines.size(); ++k) {
    const auto cells_plain = split_cells(line_of(f.plain, k));
    const auto cells_lower = split_cells(line_of(f.lower, k));
    if (cells_lower.size() != cells_plain.size() || static_cast<int>(cells_lower.size()) <= material_col) continue;
    material_fact fact;
    fact.from_table = true;
    fact.hit = hit_index;
    fact.material = clean_name(cells_plain[static_cast<std::size_t>(material_col)]);
    fact.key = material_key(fact.material);
    if (fact.key.empty() || fact.key == "-" || fact.key == "--" || fact.key == "same" || fact.key == "ditto") continue;
    if (is_digit(fact.key.front()) || fact.key.front() == '.' || has_year(fact.key)) continue;  // "2.4", "Liebe 1991"
    bool any_recall = false;
    std::string row_lower(line_of(f.lower, k));
    any_recall = marks_uncertain(row_lower);
    const std::string_view name_lower = cells_lower[static_cast<std::size_t>(material_col)];
    // A wall, slab, layer or anything with a thickness: the values describe that layer, not the bulk.
    // (judged on the name without its parenthetical: "PET (bottles, film)" is bulk PET)
    const std::string& nk = fact.key;
    fact.thin_wall_example = names_a_wall(name_lower) || mentions_thickness(nk) || first_col_is_wall ||
                             has_word(nk, "wall") || has_word(nk, "slab") || has_word(nk, "layer") ||
                             has_word(nk, "film") || has_word(nk, "shell") || has_word(nk, "coating");

    for (std::size_t c = 0; c < cells_lower.size() && c < roles.size(); ++c) {
      const std::string_view cell = cells_lower[c];
      if (cell.empty() || cell == "-" || cell == "--") continue;
      switch (roles[c]) {
        case column_role::category: {
          const std::string cat = category_from_text(cell);
          if (!cat.empty()) fact.category = cat;
          break;
        }
        case column_role::eps: {
          if (says_conductor(cell)) {  // "conductor (PEC)", "-> PEC (eps = 1 - j sigma/...)"
            fact.conductor = true;
            break;
          }
          if (auto v = scan_value(cell, 0, cell.size(), false)) {
            if (contains(cell, "apparent")) fact.apparent = v->range;
            else fact.eps = v->range;
            if (v->imag) fact.eps_imag = value_range{*v->imag, *v->imag};
          }
          if (!fact.tan_delta)
            if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;
          break;
        }
        case column_role::apparent:
          if (auto v = scan_value(cell, 0, cell.size(), false)) fact.apparent = v->range;
          break;
        case column_role::eps_imag:
          if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;  // "eps'' (or tan delta)"
          else if (auto v = scan_value(cell, 0, cell.size(), false)) fact.eps_imag = v->range;
          break;
        case column_role::frequency:
          // Values measured far below 60 GHz may not hold there (polymers do, water does not).
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.hi < 20) any_recall = true;
          break;
        case column_role::loss: {
          if (auto t = value_after_marker(cell, "tan delta")) fact.tan_delta = t;
          else if (auto t2 = value_after_marker(cell, "tan d")) fact.tan_delta = t2;
          else if (auto t3 = value_after_marker(cell, "loss tangent")) fact.tan_delta = t3;
          if (auto e = value_after_marker(cell, "eps''")) fact.eps_imag = e;
          if (auto s = conductivity_in(cell); s && s->lo >= 1e4) fact.conductor = true;
          const std::string_view h = header_lower[c];
          if (!fact.tan_delta && !fact.eps_imag && (contains(h, "tan") || contains(h, "eps''"))) {
            if (auto v = scan_value(cell, 0, cell.size(), false)) {
              if (contains(h, "tan")) fact.tan_delta = v->range;
              else fact.eps_imag = v->range;
            }
          }
          break;
        }
        case column_role::rho:
          if (auto v = scan_value(cell, 0, cell.size(), false); v && v->range.hi <= 1.0 && v->range.lo >= 0)
            fact.rho = v->range;
          break;
        case column_role::gamma:
          if (auto v = scan_value(cell, 0, cell.size(), false); v && v->range.hi <= 1.0 && v->range.lo >= 0)
            fact.rho = value_range{v->range.lo * v->range.lo, v->range.hi * v->range.hi};
          break;
        case column_role::conductivity: {
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo >= 1e4) fact.conductor = true;
          if (says_conductor(cell)) fact.conductor = true;
          break;
        }
        case column_role::wall:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.wall_mm = value_range{v->range.lo * wall_scale, v->range.hi * wall_scale};
          break;
        case column_role::diameter:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.diameter_cm = value_range{v->range.lo * dia_scale, v->range.hi * dia_scale};
          break;
        case column_role::height:
          if (auto v = scan_value(cell, 0, cell.size(), true); v && v->range.lo > 0)
            fact.height_cm = value_range{v->range.lo * hgt_scale, v->range.hi * hgt_scale};
          break;
        case column_role::wall_material:
          fact.wall_material = clean_name(cells_plain[c]);
          break;
        case column_role::notes:
          if (!fact.apparent) {
            const std::size_t p = cell.find("apparent");
            if (p != std::string_view::npos) {
              std::size_t q = p + 8;
              for (std::string_view w : {" permittivity", " eps_r", " eps"})
                if (cell.compare(q, w.size(), w) == 0) q += w.size();
              while (q < cell.size() && (cell[q] == ' ' || cell[q] == '~' || cell[q] == '=' || cell[q] == 'r' ||
                                         cell[q] == '_'))
                ++q;
              for (std::string_view w : {"about ", "around ", "approximately ", "of about ", "of "})
                if (cell.compare(q, w.size(), w) == 0) q += w.size();
              if (number_can_start(cell, q))
                if (auto v = value_at(cell, q, false)) fact.apparent = v->range;
            }
          }
          if (says_conductor(cell) && has_word(cell, "conductor") && !contains(cell, "not a conductor") &&
              !contains(cell, "conductor-like"))
            fact.conductor = fact.conductor || fact.category == "metal";
          break;
        default:
          break;
      }
    }
    // A container table: its wall column gives the thickness of the row's container.
    if (has_wall && fact.wall_mm && fact.wall_material.empty()) fact.wall_material = fact.material;
    if (fact.rho && fact.rho->lo >= 0.98 && !fact.eps) fact.conductor = true;
    if (fact.eps_imag && fact.eps_imag->lo >= 1000) fact.conductor = true;  // σ/ωε₀ of a metal
    if (fact.conductor) {
      fact.eps.reset();
      fact.eps_imag.reset();
      fact.apparent.reset();
    }
    if (fact.category.empty()) fact.category = category_from_name(name_lower);
    if (fact.category.empty()) fact.category = context_category;
    if (fact.conductor && fact.category.empty()) fact.category = "metal";
    if (fact.category == "metal" && !fact.eps && !fact.apparent && !fact.wall_mm) fact.conductor = true;
    fact.uncertain = any_recall;
    fact.evidence = shorten(f.quote(lines[k].first, lines[k].second), 300);
    fact.offset = f.origin(lines[k].first);
    if (fact.has_dielectric_value() || fact.conductor || fact.wall_mm || !fact.category.empty())
      out.push_back(std::move(fact));
  }
}

// ------------------------------------------------------------------------------------------
// Facts from sentences

struct sentence {
  std::size_t begin = 0, end = 0;  // in folded text
};

bool is_abbreviation_before(std::string_view lower, std::size_t dot) {
  static constexpr std::string_view abbr[] = {"e.g", "i.e", "et al", "fig", "approx", "vs",
                                                         "eq", "no", "ref", "cf", "resp", "ca"};
  for (auto a : abbr)
    if (dot >= a.size() && lower.substr(dot - a.size(), a.size()) == a &&
        (dot == a.size() || !is_alpha(lower[dot - a.size() - 1])))
      return true;
  return false;
}

void split_sentences(const folded& f, std::size_t begin, std::size_t end, std::vector<sentence>& out) {
  std::size_t start = begin;
  for (std::size_t i = begin; i < end; ++i) {
    const char c = f.lower[i];
    bool cut = false;
    std::size_t next = i + 1;
    if (c == ';') cut = true;
    else if ((c == '.' || c == '?' || c == '!') && (i + 1 >= end || f.lower[i + 1] == ' ' || f.lower[i + 1] == '\n')) {
      cut = !is_abbreviation_before(f.lower, i);
      // "1. " list numbers at the start of a sentence are not sentences
    }
    if (cut) {
      if (i > start) out.push_back({start, i});
      start = next;
    }
  }
  if (end > start) out.push_back({start, end});
}

struct keyword {
  std::string_view text;
  bool apparent;
};

constexpr keyword eps_keywords[] = {
    {"relative dielectric constant", false}, {"apparent relative permittivity", true},
    {"apparent permittivity", true},         {"relative permittivity", false},
    {"dielectric constant", false},          {"permittivity", false},
    {"eps_app", true},                       {"eps_r", false},
    {"epsr", false},                         {"epsilon", false},
    {"eps'", false},                         {"eps", false},
};

// Keyword at position i of `lower` (word-bounded); returns its length or 0.
std::size_t keyword_at(std::string_view lower, std::size_t i, bool& apparent) {
  if (i > 0 && (is_alpha(lower[i - 1]) || lower[i - 1] == '_')) return 0;
  for (const auto& k : eps_keywords) {
    if (lower.compare(i, k.text.size(), k.text) != 0) continue;
    const std::size_t e = i + k.text.size();
    if (k.text == "eps" || k.text == "eps'") {
      // ε″ is the loss factor, not a permittivity value
      if (lower.compare(i, 5, "eps''") == 0 || lower.compare(i, 4, "eps\"") == 0) return 0;
    }
    if (e < lower.size() && (is_alpha(lower[e]) || (k.text.back() != '\'' && lower[e] == '_' && k.text == "eps")))
      continue;
    if (k.text == "eps" && e < lower.size() && lower[e] == '_') continue;
    apparent = k.apparent;
    return k.text.size();
  }
  return 0;
}

bool is_filler(std::string_view w) {
  static constexpr std::string_view fillers[] = {
      "of", "is", "are", "was", "were", "about", "around", "approximately", "approx", "roughly", "near",
      "nearly", "close", "to", "between", "from", "typically", "only", "just", "r", "value", "in", "the",
      "range", "a", "an", "some", "equals", "measured", "nominally"};
  return std::find(std::begin(fillers), std::end(fillers), w) != std::end(fillers);
}

// The value that follows a keyword, allowing fillers ("of about", "is", "=", "~", "between") and
// frequency phrases ("at 60 GHz"). Returns nothing when anything else comes first.
std::optional<parsed_value> value_after_keyword(std::string_view lower, std::size_t i, std::size_t end) {
  const std::size_t limit = std::min(end, i + 60);
  while (i < limit) {
    const char c = lower[i];
    if (c == ' ' || c == '=' || c == '~' || c == ':' || c == ',' || c == '\'' || c == '(' || c == '_') {
      ++i;
      continue;
    }
    if (number_can_start(lower, i)) {
      auto v = value_at(lower.substr(0, end), i, false);
      if (!v) {
        // "at 60 GHz" and other unit-carrying numbers: skip them and go on
        auto n = read_number(lower, i);
        if (n && unit_follows(lower, n->end)) {
          std::size_t j = n->end;
          while (j < limit && lower[j] == ' ') ++j;
          while (j < limit && (is_alpha(lower[j]) || lower[j] == '/')) ++j;
          i = j;
          continue;
        }
        return std::nullopt;
      }
      return v;
    }
    if (is_alpha(c)) {
      std::size_t j = i;
      while (j < limit && (is_alpha(lower[j]) || lower[j] == '_')) ++j;
      const std::string_view w = lower.substr(i, j - i);
      bool ap = false;
      if (is_filler(w) || w == "at" || keyword_at(lower, i, ap) > 0 || w == "ghz") {
        i = j;
        continue;
      }
      return std::nullopt;
    }
    return std::nullopt;
  }
  return std::nullopt;
}

struct subject {
  std::vector<std::string> names;
  std::string category;  // from an appositive ", a ceramic,"
};

bool clean_part(std::string_view lower_part) {
  const auto ws = words_of(lower_part);
  if (ws.empty() || ws.size() > 5) return false;
  if (is_digit(ws.front().front())) return false;
  for (auto w : ws)
    if (is_reject_word(w)) return false;
  static constexpr std::string_view trailing[] = {"with", "of", "to", "for", "by", "in", "on", "at",
                                                  "from", "as", "than", "is", "are", "and", "or"};
  if (std::find(std::begin(trailing), std::end(trailing), ws.back()) != std::end(trailing)) return false;
  return true;
}

// Names in [b, e) of the folded sentence, split on ", " and " and ".
subject names_in(const folded& f, std::size_t b, std::size_t e) {
  subject s;
  std::string_view lower = std::string_view(f.lower).substr(b, e - b);
  std::string_view plain = std::string_view(f.plain).substr(b, e - b);
  // appositive at the end: "zirconia (zro2), a ceramic,"
  {
    std::string_view t = lower;
    std::size_t tl = t.size();
    while (tl > 0 && (t[tl - 1] == ' ' || t[tl - 1] == ',')) --tl;
    const std::size_t comma = t.substr(0, tl).rfind(',');
    if (comma != std::string_view::npos) {
      std::string_view app = trim(t.substr(comma + 1, tl - comma - 1));
      if (app.rfind("a ", 0) == 0 || app.rfind("an ", 0) == 0 || app.rfind("the ", 0) == 0) {
        const std::string cat = category_from_text(app);
        if (!cat.empty()) {
          s.category = cat;
          lower = lower.substr(0, comma);
          plain = plain.substr(0, comma);
        }
      }
    }
  }
  // Split into parts on commas, semicolons, " and ", " or ", "&"
  std::vector<std::pair<std::size_t, std::size_t>> parts;
  std::size_t start = 0;
  int depth = 0;
  for (std::size_t i = 0; i <= lower.size(); ++i) {
    if (i < lower.size() && lower[i] == '(') ++depth;
    if (i < lower.size() && lower[i] == ')' && depth > 0) --depth;
    bool cut = i == lower.size();
    std::size_t skip = 1;
    if (!cut && depth == 0) {
      if (lower[i] == ',' || lower[i] == '&' || lower[i] == '/') cut = true;
      else if (lower.compare(i, 5, " and ") == 0) {
        cut = true;
        skip = 5;
      } else if (lower.compare(i, 4, " or ") == 0) {
        cut = true;
        skip = 4;
      }
    }
    if (cut) {
      parts.emplace_back(start, i);
      start = i + skip;
      i = start - 1;
    }
  }
  std::vector<std::string> good;
  bool all_clean = true;
  for (auto [pb, pe] : parts) {
    // "human skin (biological)": a category in the parenthetical
    if (s.category.empty()) {
      const std::string_view part = lower.substr(pb, pe - pb);
      const std::size_t open = part.find('('), close = part.find(')');
      if (open != std::string_view::npos && close != std::string_view::npos && close > open) {
        const std::string_view inner = trim(part.substr(open + 1, close - open - 1));
        if (words_of(inner).size() == 1) s.category = category_from_text(inner);
        else if (const std::size_t c = find_word(inner, "category"); c != std::string_view::npos) {
          const auto ws = words_of(inner.substr(c + 8));
          if (!ws.empty()) s.category = category_from_text(ws.front());
        }
      }
    }
    const std::string name = clean_name(plain.substr(pb, pe - pb));
    std::string key = material_key(name);
    const auto ws = words_of(key);
    if (ws.size() == 2 && ws.front() == "category") {  // "water, category liquid"
      if (s.category.empty()) s.category = category_from_text(ws.back());
      continue;
    }
    if (!ws.empty() && std::find(std::begin(lead_words), std::end(lead_words), ws.front()) != std::end(lead_words)) continue;
    if (key.empty()) continue;
    if (!clean_part(key)) {
      all_clean = false;
      good.clear();
      continue;
    }
    // drop leading determiners from the shown name too
    std::string shown = name;
    for (std::string_view art : {"the ", "The ", "a ", "A ", "an ", "An ", "both ", "Both ", "all ", "All "})
      if (shown.rfind(art, 0) == 0) shown = shown.substr(art.size());
    good.push_back(shown);
  }
  (void)all_clean;
  s.names = std::move(good);
  return s;
}

// Where the subject before position `pos` starts: after the last clause boundary.
std::size_t clause_start(const folded& f, std::size_t sb, std::size_t pos) {
  std::size_t b = sb;
  int depth = 0;
  for (std::size_t i = pos; i > sb; --i) {
    const char c = f.lower[i - 1];
    if (c == ')') ++depth;
    if (c == '(') {
      if (depth == 0) {
        b = i;
        break;
      }
      --depth;
    }
    if (depth > 0) continue;
    if (c == ';' || c == ':' || c == '\n') {
      b = i;
      break;
    }
    if (c == '>' && i >= 2 && f.lower[i - 2] == '-') {
      b = i;
      break;
    }
  }
  // skip list markers "- ", "* ", "1. "
  while (b < pos && (f.lower[b] == ' ' || f.lower[b] == '-' || f.lower[b] == '*')) ++b;
  {
    std::size_t k = b;
    while (k < pos && is_digit(f.lower[k])) ++k;
    if (k > b && k < pos && (f.lower[k] == '.' || f.lower[k] == ')')) b = k + 1;
  }
  return b;
}

// Trailing words of [b, e) that sit between a subject and a keyword ("has a", "have an average").
// Returns the new end of the subject, or npos when no linking verb is found.
std::size_t strip_verb(std::string_view lower, std::size_t b, std::size_t e) {
  static constexpr std::string_view skip_words[] = {
      "a", "an", "the", "relative", "typical", "nominal", "average", "real", "complex", "effective",
      "apparent", "low", "high", "very", "mean", "bulk", "static"};
  static constexpr std::string_view verbs[] = {"has", "have", "had", "with", "shows", "show",
                                                          "exhibits", "exhibit", "possesses", "possess",
                                                          "reads", "read", "having"};
  std::size_t end = e;
  for (int guard = 0; guard < 8; ++guard) {
    while (end > b && lower[end - 1] == ' ') --end;
    std::size_t w0 = end;
    while (w0 > b && (is_alpha(lower[w0 - 1]) || lower[w0 - 1] == '_')) --w0;
    if (w0 == end) return std::string_view::npos;
    const std::string_view w = lower.substr(w0, end - w0);
    if (w == "as") {  // "reads as", "read as"
      end = w0;
      continue;
    }
    if (std::find(std::begin(verbs), std::end(verbs), w) != std::end(verbs)) return w0;
    if (std::find(std::begin(skip_words), std::end(skip_words), w) != std::end(skip_words)) {
      if (w == "static") return std::string_view::npos;  // the DC value, not the 60 GHz one
      end = w0;
      continue;
    }
    return std::string_view::npos;
  }
  return std::string_view::npos;
}

void add_sentence_fact(std::vector<material_fact>& out, const subject& subj, const material_fact& proto) {
  for (const auto& n : subj.names) {
    material_fact f = proto;
    f.material = n;
    f.key = material_key(n);
    if (f.key.empty()) continue;
    // An explicit category ("X, a ceramic,") first, then a category word in the name ("soda-lime
    // glass"), then the section heading's category carried in the prototype.
    if (!subj.category.empty()) f.category = subj.category;
    else if (const std::string c = category_from_name(f.key); !c.empty()) f.category = c;
    out.push_back(std::move(f));
  }
}

void parse_sentence(const folded& f, sentence s, const std::string& context_category, std::size_t hit_index,
                    std::string& last_subject, std::vector<material_fact>& out) {
  const std::string_view lower = std::string_view(f.lower).substr(0, s.end);
  const std::string_view sent_lower = lower.substr(s.begin);
  material_fact proto;
  proto.hit = hit_index;
  proto.uncertain = marks_uncertain(sent_lower);
  proto.thin_wall_example = names_a_wall(sent_lower);
  proto.evidence = shorten(f.quote(s.begin, s.end), 300);
  proto.offset = f.origin(s.begin);

  // Category stated for the subject in the same sentence: "X is a ceramic", ", a ceramic,".
  std::string sentence_category;
  bool any_fact = false;

  // --- permittivity statements
  std::size_t consumed = s.begin;
  for (std::size_t i = s.begin; i < s.end; ++i) {
    if (i < consumed) continue;
    bool apparent = false;
    const std::size_t klen = keyword_at(lower, i, apparent);
    if (klen == 0) continue;
    const std::size_t k0 = i, k1 = i + klen;
    {
      // "the static permittivity", "the DC permittivity": not the 60 GHz value
      std::size_t b = k0;
      while (b > s.begin && lower[b - 1] == ' ') --b;
      std::size_t w = b;
      while (w > s.begin && is_alpha(lower[w - 1])) --w;
      const std::string_view prev = lower.substr(w, b - w);
      if (prev == "static" || prev == "dc" || prev == "low-frequency") {
        consumed = k1;
        continue;
      }
    }
    if (!apparent) {
      const std::size_t look = k0 >= s.begin + 12 ? k0 - 12 : s.begin;
      if (contains(lower.substr(look, k0 - look), "apparent")) apparent = true;
    }
    subject subj;
    std::optional<parsed_value> value;
    // (a) "permittivity of X is V"
    {
      std::size_t j = k1;
      while (j < s.end && lower[j] == ' ') ++j;
      // skip an inline symbol: "permittivity eps_r of"
      bool ap = false;
      if (std::size_t kl = keyword_at(lower, j, ap); kl > 0) {
        j += kl;
        while (j < s.end && lower[j] == ' ') ++j;
      }
      if (lower.compare(j, 3, "of ") == 0) {
        const std::size_t np0 = j + 3;
        static constexpr std::string_view links[] = {" is ", " are ", " = ", " ~ ", ": ", " equals ",
                                                                " lies ", " ranges ", " was ", " were ", " reaches "};
        std::size_t best = std::string_view::npos, best_len = 0;
        for (auto l : links) {
          const std::size_t p = lower.find(l, np0);
          if (p != std::string_view::npos && p < s.end && p < np0 + 60 && p < best) {
            best = p;
            best_len = l.size();
          }
        }
        if (best != std::string_view::npos && best > np0 && number_can_start(lower, np0) == false) {
          value = value_after_keyword(lower, best + best_len - 1, s.end);
          if (value) subj = names_in(f, np0, best);
        }
      }
    }
    // (d) "its relative permittivity is V" → the previous sentence's subject
    if (!value) {
      std::size_t b = k0;
      while (b > s.begin && lower[b - 1] == ' ') --b;
      const bool its = b >= s.begin + 3 && lower.substr(b - 3, 3) == "its" && (b - 3 == s.begin || !is_alpha(lower[b - 4]));
      // "its relative / complex / measured / dielectric ... permittivity"
      bool its_rel = false;
      if (!its) {
        std::size_t w = b;
        for (int n = 0; n < 2 && !its_rel; ++n) {
          std::size_t w0 = w;
          while (w0 > s.begin && is_alpha(lower[w0 - 1])) --w0;
          const std::string_view adj = lower.substr(w0, w - w0);
          if (adj != "relative" && adj != "complex" && adj != "measured" && adj != "effective" && adj != "bulk")
            break;
          w = w0;
          while (w > s.begin && lower[w - 1] == ' ') --w;
          its_rel = w >= s.begin + 3 && lower.substr(w - 3, 3) == "its" && (w - 3 == s.begin || !is_alpha(lower[w - 4]));
        }
      }
      if ((its || its_rel) && !last_subject.empty()) {
        auto v = value_after_keyword(lower, k1, s.end);
        if (v) {
          value = v;
          subj.names = {last_subject};
          // and the category stated for it earlier ("Yttria is a ceramic. Its ...")
          const std::string key = material_key(last_subject);
          for (auto it = out.rbegin(); it != out.rend(); ++it)
            if (it->key == key && !it->category.empty()) {
              subj.category = it->category;
              break;
            }
        }
      }
    }
    // (b) "X (eps_r ~ 3.0)" and (c) "X has a relative permittivity of about 5 to 7"
    if (!value) {
      auto v = value_after_keyword(lower, k1, s.end);
      if (v) {
        // inside an open parenthesis?
        std::size_t open = std::string_view::npos;
        int depth = 0;
        for (std::size_t p = k0; p > s.begin; --p) {
          const char c = lower[p - 1];
          if (c == ')') ++depth;
          else if (c == '(') {
            if (depth == 0) {
              open = p - 1;
              break;
            }
            --depth;
          }
        }
        bool close_paren = false;
        if (open != std::string_view::npos) {
          // "(eps_r ~ 3.0)", "(apparent eps_r ~ 30)": only a qualifier between "(" and the keyword
          const std::string_view between = trim(lower.substr(open + 1, k0 - open - 1));
          close_paren = between.empty() || between == "apparent" || between == "relative" || between == "bulk";
        }
        if (open != std::string_view::npos && open > s.begin && !close_paren) {
          value.reset();  // inside a parenthetical remark that is not about the word before it
        } else if (open != std::string_view::npos && open > s.begin) {
          // the words right before "(" back to a boundary or a verb/preposition
          std::size_t e = open;
          while (e > s.begin && lower[e - 1] == ' ') --e;
          std::size_t b = clause_start(f, s.begin, e);
          // cut after the last verb/preposition
          static constexpr std::string_view cutters[] = {
              " is ", " are ", " has ", " have ", " to ", " of ", " for ", " with ", " by ", " in ", " on ",
              " at ", " from ", " than ", " as ", " like ", " reads ", " gives ", " -> ", " was ", " fits ",
              " see "};
          for (auto c : cutters) {
            const std::size_t p = lower.substr(0, e).rfind(c);
            if (p != std::string_view::npos && p + c.size() > b && p >= b) b = p + c.size();
          }
          const auto ws = words_of(lower.substr(b, e - b));
          if (!ws.empty() && ws.size() <= 4) {
            subj = names_in(f, b, e);
            value = v;
            // "X (eps ~ 8 - j11, category biological)"
            const std::size_t close = lower.find(')', k0);
            if (subj.category.empty() && close != std::string_view::npos && close < s.end) {
              const std::string_view inner = lower.substr(open + 1, close - open - 1);
              if (const std::size_t c = find_word(inner, "category"); c != std::string_view::npos) {
                const auto cw = words_of(inner.substr(c + 8));
                if (!cw.empty()) subj.category = category_from_text(cw.front());
              }
            }
          }
        } else {
          const std::size_t cs = clause_start(f, s.begin, k0);
          const std::size_t verb = strip_verb(lower, cs, k0);
          if (verb != std::string_view::npos && verb > cs) {
            subj = names_in(f, cs, verb);
            value = v;
          }
        }
      }
    }
    if (!value || subj.names.empty()) continue;
    material_fact fact = proto;
    if (apparent) fact.apparent = value->range;
    else fact.eps = value->range;
    // "... with a low loss tangent of about 0.001", "tan delta 0.01"
    for (std::string_view marker : {"loss tangent", "tan delta"}) {
      const std::size_t p = sent_lower.find(marker);
      if (p == std::string_view::npos || fact.tan_delta) continue;
      const std::size_t abs_p = s.begin + p + marker.size();
      if (auto t = value_after_keyword(lower, abs_p, s.end); t && t->range.hi < 1.0) fact.tan_delta = t->range;
    }
    if (value->imag) fact.eps_imag = value_range{*value->imag, *value->imag};
    if (fact.eps && fact.eps->lo < 1.0) continue;  // not a relative permittivity
    if (fact.apparent && fact.apparent->lo < 1.0) continue;
    if (subj.category.empty()) subj.category = sentence_category;
    if (fact.category.empty()) fact.category = context_category;  // the section heading's category
    add_sentence_fact(out, subj, fact);
    last_subject = subj.names.front();
    consumed = value->end;
    any_fact = true;
  }

  // --- conductor statements: "X is a (good) conductor", "X are metals"
  static constexpr std::string_view links[] = {" is ", " are ", " behaves as ", " behave as "};
  for (auto l : links) {
    for (std::size_t p = lower.find(l, s.begin); p != std::string_view::npos && p < s.end;
         p = lower.find(l, p + 1)) {
      std::size_t q = p + l.size();
      bool negated = false;
      if (lower.compare(q, 4, "not ") == 0) negated = true;
      static constexpr std::string_view adj[] = {"a ", "an ", "the ", "good ", "excellent ",
                                                            "perfect ", "electric ", "electrical ", "very ",
                                                            "highly ", "strong ", "near-perfect "};
      for (bool again = true; again;) {
        again = false;
        for (auto a : adj)
          if (lower.compare(q, a.size(), a) == 0) {
            q += a.size();
            again = true;
          }
      }
      bool conductor = false;
      std::string category;
      if (lower.compare(q, 9, "conductor") == 0 && (q + 9 >= s.end || (lower[q + 9] != '-' && lower[q + 9] != '_'))) {
        conductor = true;
        category = "metal";
      } else if (lower.compare(q, 5, "metal") == 0 && (q + 5 >= s.end || !is_alpha(lower[q + 5]) ||
                                                       lower.compare(q, 6, "metals") == 0 ||
                                                       lower.compare(q, 8, "metallic") == 0)) {
        conductor = true;
        category = "metal";
      } else {
        // "X is a (dense technical) ceramic" (category only): a category word, after at most three
        // other words, that ends the clause.
        std::size_t w0 = q;
        for (int nwords = 0; nwords < 4 && w0 < s.end; ++nwords) {
          std::size_t e = w0;
          while (e < s.end && (is_alpha(lower[e]) || lower[e] == '-')) ++e;
          if (e == w0) break;
          const std::string_view cat = category_of_word(lower.substr(w0, e - w0));
          const bool ends_clause = category_word_ends_noun_phrase(lower, e, s.end);
          if (!cat.empty()) {
            if (ends_clause) category = std::string(cat);
            break;
          }
          if (e >= s.end || lower[e] != ' ') break;
          w0 = e + 1;
        }
      }
      if (negated || category.empty()) continue;
      const std::size_t cs = clause_start(f, s.begin, p);
      subject subj = names_in(f, cs, p);
      if (subj.names.empty()) continue;
      if (conductor) {
        material_fact fact = proto;
        fact.conductor = true;
        fact.category = "metal";
        add_sentence_fact(out, subj, fact);
        any_fact = true;
      } else {
        sentence_category = category;
        material_fact fact = proto;
        fact.category = category;
        add_sentence_fact(out, subj, fact);
        // give the category to facts of this sentence that have none
        for (auto& o : out)
          if (o.hit == hit_index && o.category.empty() && o.evidence == proto.evidence) o.category = category;
      }
      last_subject = subj.names.front();
    }
  }
  (void)any_fact;
}

}  // namespace

// ------------------------------------------------------------------------------------------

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

std::vector<material_fact> extract_facts(std::string_view text, std::size_t hit_index) {
  std::vector<material_fact> out;
  folded f = fold(text);
  // Lines
  std::vector<std::pair<std::size_t, std::size_t>> lines;
  for (std::size_t i = 0; i <= f.plain.size();) {
    std::size_t j = f.plain.find('\n', i);
    if (j == std::string::npos) j = f.plain.size();
    lines.emplace_back(i, j);
    i = j + 1;
    if (j == f.plain.size()) break;
  }
  auto line_lower = [&](std::size_t k) {
    return trim(std::string_view(f.lower).substr(lines[k].first, lines[k].second - lines[k].first));
  };
  std::string context_category;
  std::string last_subject;
  std::size_t k = 0;
  // The chunker starts every chunk with its heading path: a first line followed by a blank line.
  if (lines.size() >= 2 && line_lower(1).empty() && !line_lower(0).empty() && line_lower(0).front() != '|' &&
      line_lower(0).back() != '.') {
    context_category = heading_category(line_lower(0));
    k = 1;
  }
  std::size_t para_begin = std::string::npos, para_end = 0;
  auto flush_paragraph = [&] {
    if (para_begin == std::string::npos) return;
    // A paragraph's line breaks are spaces ("relative\npermittivity").
    for (std::size_t i = para_begin; i < para_end; ++i)
      if (f.plain[i] == '\n') f.plain[i] = f.lower[i] = ' ';
    std::vector<sentence> sents;
    split_sentences(f, para_begin, para_end, sents);
    for (auto s : sents) parse_sentence(f, s, context_category, hit_index, last_subject, out);
    para_begin = std::string::npos;
  };
  while (k < lines.size()) {
    const std::string_view l = line_lower(k);
    if (!l.empty() && l.front() == '|') {
      flush_paragraph();
      std::vector<std::pair<std::size_t, std::size_t>> tbl;
      while (k < lines.size() && !line_lower(k).empty() && line_lower(k).front() == '|') tbl.push_back(lines[k++]);
      parse_table(f, tbl, context_category, hit_index, out);
      continue;
    }
    if (l.empty()) {
      flush_paragraph();
      ++k;
      continue;
    }
    if (l.front() == '#') {
      flush_paragraph();
      std::size_t h = 0;
      while (h < l.size() && l[h] == '#') ++h;
      context_category = category_from_text(l.substr(h));
      ++k;
      continue;
    }
    // list items start a new paragraph
    if (l.rfind("- ", 0) == 0 || l.rfind("* ", 0) == 0 || (is_digit(l.front()) && l.size() > 2 && l[1] == '.')) {
      flush_paragraph();
    }
    if (para_begin == std::string::npos) para_begin = lines[k].first;
    para_end = lines[k].second;
    ++k;
  }
  flush_paragraph();
  // Newlines inside paragraphs were kept; evidence strings read better on one line.
  for (auto& fact : out)
    for (char& c : fact.evidence)
      if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  return out;
}

std::vector<material_fact> extract_facts(std::span<const hit> hits) {
  std::vector<material_fact> out;
  for (std::size_t i = 0; i < hits.size(); ++i) {
    auto f = extract_facts(hits[i].chunk.text, i);
    out.insert(out.end(), std::make_move_iterator(f.begin()), std::make_move_iterator(f.end()));
  }
  return out;
}

}  // namespace llmaterial::rag::detail
