#include "text_util.hpp"

#include <algorithm>
#include <array>

namespace llmaterial::rag::detail {

bool decode_utf8(std::string_view s, std::size_t& i, char32_t& cp) noexcept {
  const auto b0 = static_cast<unsigned char>(s[i]);
  if (b0 < 0x80) { cp = b0; ++i; return true; }
  int len = 0;
  char32_t min = 0;
  if ((b0 & 0xE0) == 0xC0) { len = 2; cp = b0 & 0x1F; min = 0x80; }
  else if ((b0 & 0xF0) == 0xE0) { len = 3; cp = b0 & 0x0F; min = 0x800; }
  else if ((b0 & 0xF8) == 0xF0) { len = 4; cp = b0 & 0x07; min = 0x10000; }
  else { ++i; return false; }
  if (i + len > s.size()) { ++i; return false; }
  for (int k = 1; k < len; ++k) {
    const auto b = static_cast<unsigned char>(s[i + k]);
    if ((b & 0xC0) != 0x80) { ++i; return false; }
    cp = (cp << 6) | (b & 0x3F);
  }
  if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) { ++i; return false; }
  i += len;
  return true;
}

void append_utf8(std::string& out, char32_t cp) {
  if (cp < 0x80) {
    out.push_back(char(cp));
  } else if (cp < 0x800) {
    out.push_back(char(0xC0 | (cp >> 6)));
    out.push_back(char(0x80 | (cp & 0x3F)));
  } else if (cp < 0x10000) {
    out.push_back(char(0xE0 | (cp >> 12)));
    out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(char(0x80 | (cp & 0x3F)));
  } else {
    out.push_back(char(0xF0 | (cp >> 18)));
    out.push_back(char(0x80 | ((cp >> 12) & 0x3F)));
    out.push_back(char(0x80 | ((cp >> 6) & 0x3F)));
    out.push_back(char(0x80 | (cp & 0x3F)));
  }
}

std::size_t first_invalid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  char32_t cp = 0;
  while (i < s.size()) {
    if (static_cast<unsigned char>(s[i]) < 0x80) { ++i; continue; }
    const std::size_t at = i;
    if (!decode_utf8(s, i, cp)) return at;
  }
  return std::string_view::npos;
}

std::size_t utf8_floor(std::string_view s, std::size_t pos) noexcept {
  if (pos >= s.size()) return s.size();
  while (pos > 0 && (static_cast<unsigned char>(s[pos]) & 0xC0) == 0x80) --pos;
  return pos;
}

char32_t fold_case(char32_t c) noexcept {
  if (c < 0x80) return (c >= 'A' && c <= 'Z') ? c + 32 : c;
  if (c >= 0xC0 && c <= 0xDE && c != 0xD7) return c + 32;              // Latin-1 capitals
  if (c == 0xB5) return 0x3BC;                                          // micro sign → μ
  if (c >= 0x100 && c <= 0x17F) {                                       // Latin Extended-A pairs
    if (c == 0x130) return 'i';
    if (c == 0x138 || c == 0x149) return c;
    if (c == 0x178) return 0xFF;
    if ((c >= 0x139 && c <= 0x148) || (c >= 0x179 && c <= 0x17E)) return (c & 1) ? c + 1 : c;
    return (c & 1) ? c : c + 1;
  }
  if (c >= 0x391 && c <= 0x3AB && c != 0x3A2) return c + 32;            // Greek capitals
  if (c == 0x386) return 0x3AC;
  if (c >= 0x388 && c <= 0x38A) return c + 37;
  if (c == 0x38C) return 0x3CC;
  if (c == 0x38E || c == 0x38F) return c + 63;
  if (c == 0x3C2) return 0x3C3;                                         // final sigma
  if (c == 0x3F5) return 0x3B5;                                         // lunate epsilon
  if (c == 0x3D1) return 0x3B8;                                         // theta symbol
  if (c == 0x3D5) return 0x3C6;                                         // phi symbol
  if (c >= 0x410 && c <= 0x42F) return c + 32;                          // Cyrillic
  if (c >= 0x400 && c <= 0x40F) return c + 80;
  return c;
}

bool is_word_char(char32_t c) noexcept {
  if (c < 0x80) return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z');
  if (c < 0xC0) return c == 0xB5 || c == 0xAA || c == 0xBA || c == 0xB2 || c == 0xB3 || c == 0xB9;
  if (c == 0xD7 || c == 0xF7) return false;
  if (c >= 0x2000 && c <= 0x2BFF) return false;  // punctuation, super/subscripts, symbols, arrows, math
  if (c >= 0x3000 && c <= 0x303F) return false;
  if (c >= 0xFE00 && c <= 0xFE0F) return false;
  if (c == 0xFEFF || c == 0xFFFD) return false;
  if (c >= 0x300 && c <= 0x36F) return true;     // combining marks stay inside their word
  return true;
}

void tokenize_lower(std::string_view text, std::string& buffer,
                    std::vector<std::pair<std::uint32_t, std::uint32_t>>& spans) {
  buffer.clear();
  spans.clear();
  std::size_t i = 0;
  bool in_word = false;
  bool word_is_digits = false;  // all digits so far: a '.' or ',' followed by a digit continues it
  std::uint32_t start = 0;
  auto close = [&] {
    if (in_word) spans.emplace_back(start, std::uint32_t(buffer.size()) - start);
    in_word = false;
  };
  while (i < text.size()) {
    const auto b = static_cast<unsigned char>(text[i]);
    char32_t cp;
    if (b < 0x80) {
      cp = b;
      ++i;
    } else if (!decode_utf8(text, i, cp)) {
      close();
      continue;
    }
    if (is_word_char(cp)) {
      const bool digit = cp >= '0' && cp <= '9';
      if (!in_word) {
        in_word = true;
        word_is_digits = digit;
        start = std::uint32_t(buffer.size());
      } else if (!digit) {
        word_is_digits = false;
      }
      const char32_t f = fold_case(cp);
      if (f < 0x80) buffer.push_back(char(f)); else append_utf8(buffer, f);
    } else if ((cp == '.' || cp == ',') && in_word && word_is_digits && i < text.size() && text[i] >= '0' &&
               text[i] <= '9') {
      buffer.push_back(char(cp));
    } else {
      close();
    }
  }
  close();
}

namespace {
// Sorted for binary search.
constexpr std::array<std::string_view, 120> k_stop_words = {
    "a",       "about", "above", "after",  "again", "against", "all",   "also",   "am",     "an",
    "and",     "any",   "are",   "as",     "at",    "be",      "been",  "before", "being",  "below",
    "between", "both",  "but",   "by",     "can",   "could",   "did",   "do",     "does",   "doing",
    "down",    "during", "each", "few",    "for",   "from",    "further", "had",  "has",    "have",
    "having",  "he",    "her",   "here",   "hers",  "him",     "his",   "how",    "i",      "if",
    "in",      "into",  "is",    "it",     "its",   "itself",  "just",  "may",    "me",     "might",
    "more",    "most",  "much",  "must",   "my",    "no",      "nor",   "not",    "of",     "off",
    "on",      "once",  "only",  "or",     "other", "our",     "out",   "over",   "own",    "same",
    "she",     "should", "so",   "some",   "such",  "than",    "that",  "the",    "their",  "them",
    "then",    "there", "these", "they",   "this",  "those",   "through", "to",   "too",    "under",
    "until",   "up",    "very",  "was",    "we",    "were",    "what",  "when",   "where",  "which",
    "while",   "who",   "whom",  "why",    "will",  "with",    "would", "you",    "your",   "yours"};
static_assert(std::is_sorted(k_stop_words.begin(), k_stop_words.end()));
}  // namespace

bool is_stop_word(std::string_view word) noexcept {
  return std::binary_search(k_stop_words.begin(), k_stop_words.end(), word);
}

bool is_number(std::string_view word) noexcept {
  if (word.empty()) return false;
  for (char c : word)
    if (!((c >= '0' && c <= '9') || c == '.' || c == ',')) return false;
  return word.front() >= '0' && word.front() <= '9';
}

int atx_heading(std::string_view line, std::string& text) {
  auto trim = [](std::string_view t) {
    while (!t.empty() && (t.front() == ' ' || t.front() == '\t' || t.front() == '\r')) t.remove_prefix(1);
    while (!t.empty() && (t.back() == ' ' || t.back() == '\t' || t.back() == '\r')) t.remove_suffix(1);
    return t;
  };
  std::string_view t = line;
  std::size_t lead = 0;
  while (lead < t.size() && lead < 4 && t[lead] == ' ') ++lead;
  if (lead > 3) return 0;
  t.remove_prefix(lead);
  int level = 0;
  while (level < int(t.size()) && t[level] == '#') ++level;
  if (level < 1 || level > 6) return 0;
  if (std::size_t(level) < t.size() && t[level] != ' ' && t[level] != '\t') return 0;
  t.remove_prefix(level);
  t = trim(t);
  while (!t.empty() && t.back() == '#') t.remove_suffix(1);
  text = std::string(trim(t));
  return level;
}

}  // namespace llmaterial::rag::detail
