#pragma once
// Private to llmaterial_rag: the UTF-8 and word-level helpers shared by the parser, the chunker,
// the built-in embedder and the FTS query sanitiser, so all of them agree on what a "word" is.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace llmaterial::rag::detail {

/// Decodes one code point at s[i] and advances i. Returns false (i advanced by one byte) on an
/// invalid, overlong or surrogate sequence.
bool decode_utf8(std::string_view s, std::size_t& i, char32_t& cp) noexcept;
/// Appends `cp` encoded as UTF-8.
void append_utf8(std::string& out, char32_t cp);
/// Index of the first invalid byte, or npos when `s` is valid UTF-8.
std::size_t first_invalid_utf8(std::string_view s) noexcept;
/// Largest n ≤ pos such that s[n] starts a code point (n == s.size() allowed).
std::size_t utf8_floor(std::string_view s, std::size_t pos) noexcept;

/// Simple case folding for Latin, Latin-1, Greek and Cyrillic (what our documents contain);
/// lunate epsilon, final sigma and the micro sign fold to their plain Greek letters.
char32_t fold_case(char32_t c) noexcept;
/// Letters and digits of any script (punctuation, symbols and spaces are separators).
bool is_word_char(char32_t c) noexcept;

/// Lower-cased words of `text`: word i is buffer.substr(spans[i].first, spans[i].second).
/// A number keeps its decimal point ("6.31", "1,5"). Both outputs are cleared first and reused,
/// so a caller that keeps them avoids allocations.
void tokenize_lower(std::string_view text, std::string& buffer,
                    std::vector<std::pair<std::uint32_t, std::uint32_t>>& spans);

/// A Markdown ATX heading: "## Title ##" → 2 with text "Title"; up to 3 leading spaces, 1–6 '#'
/// followed by a space, a tab or the end of the line. 0 (text untouched) when `line` is not one.
/// The chunker, the format sniffing and the title all read headings through this.
int atx_heading(std::string_view line, std::string& text);

/// English function words that carry no retrieval signal ("of", "the", "at", ...); `word` lower case.
bool is_stop_word(std::string_view word) noexcept;
/// Digits with optional decimal separators.
bool is_number(std::string_view word) noexcept;

/// The text clean-up of parse_document (document.hpp): CRLF/CR → LF, controls and zero-width
/// characters dropped, exotic spaces → space, ligatures expanded, soft hyphens removed, common
/// combining accents composed, space runs folded, hyphenated line breaks joined, blank-line runs
/// collapsed to one. `keep_indent` keeps leading spaces (Markdown); otherwise they are dropped.
/// Defined in document.cpp.
std::string normalize_text(std::string_view in, bool keep_indent);

}  // namespace llmaterial::rag::detail
