// Text folding, words and numbers for fact extraction (fact_extraction_internal.hpp).
//
// The text is first folded into an ASCII-ish form (ε → "eps", – → "-", ≈ → "~", ± → "+/-",
// subscript digits → digits, ...) kept twice, as written and lower-cased, with identical byte
// positions so that names keep their spelling.
#include "fact_extraction_internal.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

namespace llmaterial::rag::detail {

namespace {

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

}  // namespace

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

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\n')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\n')) s.remove_suffix(1);
  return s;
}

// Whole-word search in lower-case text.
std::size_t find_word(std::string_view s, std::string_view w, std::size_t from) {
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

// ---- numbers --------------------------------------------------------------------------------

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

}  // namespace llmaterial::rag::detail
