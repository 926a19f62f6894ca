#pragma once
// What the fact-extraction files share (private to llmaterial_rag; fact_extraction.hpp stays the
// interface the rest of rag uses):
//   fact_text.cpp        the text folded to ASCII-ish form, words, numbers and values
//   fact_words.cpp       words that never name a material, categories, material names and keys, cues
//   fact_tables.cpp      facts from Markdown table rows
//   fact_sentences.cpp   facts from sentences
//   fact_extraction.cpp  a chunk cut into its heading, tables and paragraphs (extract_facts)
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fact_extraction.hpp"

namespace llmaterial::rag::detail {

// ---- text (fact_text.cpp) --------------------------------------------------------------------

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

/// The text folded twice (as written and lower-cased) with identical byte positions.
folded fold(std::string_view in);

inline bool is_alpha(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
inline bool is_digit(char c) { return c >= '0' && c <= '9'; }
inline bool is_word(char c) { return is_alpha(c) || is_digit(c) || c == '_' || static_cast<unsigned char>(c) >= 0x80; }

std::string_view trim(std::string_view s);
inline bool contains(std::string_view hay, std::string_view needle) { return hay.find(needle) != std::string_view::npos; }
/// Whole-word search in lower-case text.
std::size_t find_word(std::string_view s, std::string_view w, std::size_t from = 0);
bool has_word(std::string_view s, std::string_view w);
std::vector<std::string_view> words_of(std::string_view s);
/// At most n bytes of the trimmed text, cut at a UTF-8 boundary, "..." appended when cut.
std::string shorten(std::string_view s, std::size_t n);

// ---- numbers (fact_text.cpp) -----------------------------------------------------------------

/// Whether a unit ("GHz", "mm", "%", ...) follows position `pos`.
bool unit_follows(std::string_view s, std::size_t pos);

struct number_token {
  double value = 0;
  std::size_t begin = 0, end = 0;
};

std::optional<number_token> read_number(std::string_view s, std::size_t i);
bool number_can_start(std::string_view s, std::size_t i);

struct parsed_value {
  value_range range;
  std::optional<double> imag;  // "10.9 - j19.7"
  std::size_t begin = 0, end = 0;
};

std::optional<parsed_value> value_at(std::string_view s, std::size_t i, bool allow_units);
/// The first value in [begin, end).
std::optional<parsed_value> scan_value(std::string_view s, std::size_t begin, std::size_t end, bool allow_units);

// ---- words, categories, names, cues (fact_words.cpp) -----------------------------------------

bool is_reject_word(std::string_view w);
bool category_word_ends_noun_phrase(std::string_view lower, std::size_t e, std::size_t end);
std::string_view category_of_word(std::string_view w);
bool marks_uncertain(std::string_view lower);
bool mentions_thickness(std::string_view lower);
bool names_a_wall(std::string_view lower);
std::string clean_name(std::string_view name);
std::string category_from_name(std::string_view name);
std::string heading_category(std::string_view heading_lower);

// ---- tables (fact_tables.cpp) ----------------------------------------------------------------

/// Facts of one Markdown table: `lines` are [begin, end) byte ranges of its rows in `f`.
void parse_table(const folded& f, const std::vector<std::pair<std::size_t, std::size_t>>& lines,
                 const std::string& context_category, std::size_t hit_index, std::vector<material_fact>& out);

// ---- sentences (fact_sentences.cpp) ----------------------------------------------------------

struct sentence {
  std::size_t begin = 0, end = 0;  // in folded text
};

void split_sentences(const folded& f, std::size_t begin, std::size_t end, std::vector<sentence>& out);
/// Facts of one sentence; `last_subject` carries the subject to the next sentence ("It has ...").
void parse_sentence(const folded& f, sentence s, const std::string& context_category, std::size_t hit_index,
                    std::string& last_subject, std::vector<material_fact>& out);

}  // namespace llmaterial::rag::detail
