// Reading material facts out of retrieved text (fact_extraction.hpp).
//
// Hand-written scanners, no std::regex: the reasoner runs this on every identification and it
// must stay well under a millisecond per chunk. The text is first folded into an ASCII-ish form
// (ε → "eps", – → "-", ≈ → "~", ± → "+/-", subscript digits → digits, ...) kept twice, as written
// and lower-cased, with identical byte positions so that names keep their spelling.
//
// The pieces: fact_text.cpp (folding, words, numbers), fact_words.cpp (categories, material keys,
// cues), fact_tables.cpp (table rows), fact_sentences.cpp (sentences); this file cuts a chunk into
// its heading, tables and paragraphs and hands each to them.
#include "fact_extraction.hpp"

#include <iterator>
#include <string>

#include "fact_extraction_internal.hpp"

namespace llmaterial::rag::detail {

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
