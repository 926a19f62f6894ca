// Structure-aware chunking (document.hpp: chunk_document).
//
// Two passes. First the pages are read into a stream of headings and blocks (paragraph, table,
// list, code), each block remembering its page; headings are Markdown ATX/setext headings, and for
// PDFs single-line blocks that look like numbered section titles ("2.3 Soda-lime glass"). Then each
// section (the blocks under one heading path) is packed greedily into chunks: blocks are added while
// the chunk is shorter than target_chars and the next block still fits under max_chars; a block
// that alone is too large is cut first (paragraphs between sentences, tables between rows with the
// header repeated, lists between items, code between lines; a sentence or row longer than that at a
// space, never inside a word unless one word is longer than a whole chunk). When a section goes on
// in a new chunk, that chunk starts with the last whole sentences (≤ overlap_chars) of the previous
// chunk's final paragraph; overlap never crosses a heading, and tables and lists give none (their
// header row, repeated, is the context). Every chunk's text starts with "heading path\n\n".
#include <algorithm>
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/rag/document.hpp"
#include "text_util.hpp"

namespace llmaterial::rag {
namespace {

enum class block_kind { paragraph, table, list, code };

struct block {
  block_kind kind = block_kind::paragraph;
  std::vector<std::string> lines;
  int page = 1;
};

struct section {
  std::string heading_path;
  int level = 0;        // 0 = before the first heading
  int heading_page = 1;
  std::vector<block> blocks;
};

struct piece {
  std::string text;
  int page_start = 1, page_end = 1;
  block_kind kind = block_kind::paragraph;
  bool continues = false;  // the rest of the previous piece's paragraph (join with a space)
};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

bool is_blank(std::string_view s) { return trim(s).empty(); }

bool is_rule_of(std::string_view line, char c) {
  line = trim(line);
  if (line.size() < 3) return false;
  int count = 0;
  for (char ch : line) {
    if (ch == c) ++count;
    else if (ch != ' ') return false;
  }
  return count >= 3;
}

bool is_table_separator(std::string_view line) {
  line = trim(line);
  if (line.find('-') == std::string_view::npos) return false;
  if (line.find_first_not_of("|-: ") != std::string_view::npos) return false;
  return line.find('|') != std::string_view::npos || line.find("---") != std::string_view::npos;
}

bool is_table_row(std::string_view line) {
  line = trim(line);
  return !line.empty() && line.front() == '|';
}

bool is_list_item(std::string_view line) {
  std::size_t i = 0;
  while (i < line.size() && line[i] == ' ') ++i;
  if (i >= line.size()) return false;
  if ((line[i] == '-' || line[i] == '*' || line[i] == '+') && i + 1 < line.size() && line[i + 1] == ' ')
    return !is_rule_of(line, line[i]);
  std::size_t d = i;
  while (d < line.size() && d - i < 9 && line[d] >= '0' && line[d] <= '9') ++d;
  return d > i && d + 1 < line.size() && (line[d] == '.' || line[d] == ')') && line[d + 1] == ' ';
}

bool is_fence(std::string_view line, std::string_view& marker) {
  std::string_view t = trim(line);
  if (t.substr(0, 3) == "```" || t.substr(0, 3) == "~~~") {
    marker = t.substr(0, 3);
    return true;
  }
  return false;
}

// PDF text has no markup; a single-line block like "3.2 Borosilicate glass" is taken as a heading.
int numbered_heading(std::string_view line, std::string& text) {
  line = trim(line);
  if (line.size() > 80 || line.size() < 3) return 0;
  std::size_t i = 0;
  int level = 1;
  if (!(line[0] >= '1' && line[0] <= '9')) return 0;
  while (i < line.size() && ((line[i] >= '0' && line[i] <= '9') || line[i] == '.')) {
    if (line[i] == '.' && i + 1 < line.size() && line[i + 1] >= '0' && line[i + 1] <= '9') ++level;
    ++i;
  }
  if (i >= line.size() || line[i] != ' ' || level > 4) return 0;
  std::string_view title = trim(line.substr(i));
  if (title.empty() || !(title[0] >= 'A' && title[0] <= 'Z')) return 0;
  const char last = title.back();
  if (last == '.' || last == ':' || last == ';' || last == ',' || (last >= '0' && last <= '9')) return 0;
  if (std::count(title.begin(), title.end(), ' ') > 9) return 0;
  if (title.find('|') != std::string_view::npos) return 0;
  text = std::string(line);
  return level;
}

// ---- pass 1: pages → sections of blocks -------------------------------------------------------

class structure_reader {
 public:
  explicit structure_reader(document_format format) : format_(format) { sections_.emplace_back(); }

  void read_page(const page_text& page) {
    page_ = page.page;
    std::vector<std::string_view> lines;
    std::string_view text = page.text;
    std::size_t start = 0;
    while (start <= text.size()) {
      std::size_t nl = text.find('\n', start);
      if (nl == std::string_view::npos) nl = text.size();
      std::string_view line = text.substr(start, nl - start);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      lines.push_back(line);
      start = nl + 1;
    }
    const bool markdown = format_ == document_format::markdown;
    for (std::size_t n = 0; n < lines.size(); ++n) {
      const std::string_view line = lines[n];
      std::string_view marker;
      if (in_code_) {
        cur_.lines.emplace_back(line);
        if (is_fence(line, marker) && marker == fence_) {
          in_code_ = false;
          end_block();
        }
        continue;
      }
      if (markdown && is_fence(line, marker)) {
        end_block();
        in_code_ = true;
        fence_ = std::string(marker);
        start_block(block_kind::code);
        cur_.lines.emplace_back(line);
        continue;
      }
      if (is_blank(line)) {
        end_block();
        continue;
      }
      std::string heading;
      if (markdown) {
        if (const int level = detail::atx_heading(line, heading); level > 0) {
          end_block();
          add_heading(level, heading);
          continue;
        }
        // setext: a one-line paragraph underlined with === (h1) or --- (h2)
        if (open_ && cur_.kind == block_kind::paragraph && cur_.lines.size() == 1 &&
            (is_rule_of(line, '=') || is_rule_of(line, '-'))) {
          const std::string title(trim(cur_.lines.front()));
          open_ = false;
          cur_.lines.clear();
          add_heading(line.find('=') != std::string_view::npos ? 1 : 2, title);
          continue;
        }
        if (is_rule_of(line, '-') || is_rule_of(line, '*') || is_rule_of(line, '_')) {
          end_block();  // thematic break
          continue;
        }
      }
      const bool table_start = is_table_row(line) ||
                               (line.find('|') != std::string_view::npos && n + 1 < lines.size() &&
                                is_table_separator(lines[n + 1]));
      if (open_ && cur_.kind == block_kind::table) {
        if (line.find('|') != std::string_view::npos) {
          cur_.lines.emplace_back(trim(line));
          continue;
        }
        end_block();
      }
      if (table_start) {
        end_block();
        start_block(block_kind::table);
        cur_.lines.emplace_back(trim(line));
        continue;
      }
      if (is_list_item(line)) {
        if (!(open_ && cur_.kind == block_kind::list)) {
          end_block();
          start_block(block_kind::list);
        }
        cur_.lines.emplace_back(line);
        continue;
      }
      if (open_ && cur_.kind == block_kind::list && line.front() == ' ') {  // continuation of an item
        cur_.lines.emplace_back(line);
        continue;
      }
      if (open_ && cur_.kind == block_kind::list) end_block();
      if (!open_) start_block(block_kind::paragraph);
      cur_.lines.emplace_back(trim(line));
    }
    if (!in_code_) end_block();  // blocks do not run across pages (provenance stays exact)
  }

  std::vector<section> finish() {
    if (in_code_) {
      in_code_ = false;
      end_block();
    }
    return std::move(sections_);
  }

 private:
  void start_block(block_kind kind) {
    cur_ = block{};
    cur_.kind = kind;
    cur_.page = page_;
    open_ = true;
  }
  void end_block() {
    if (!open_) return;
    open_ = false;
    if (cur_.lines.empty()) return;
    std::string heading;
    if (format_ == document_format::pdf && cur_.kind == block_kind::paragraph && cur_.lines.size() == 1)
      if (const int level = numbered_heading(cur_.lines.front(), heading); level > 0) {
        add_heading(level, heading);
        return;
      }
    sections_.back().blocks.push_back(std::move(cur_));
    cur_ = block{};
  }
  void add_heading(int level, std::string text) {
    if (text.size() > 200) text.resize(detail::utf8_floor(text, 200));
    while (!stack_.empty() && stack_.back().first >= level) stack_.pop_back();
    stack_.emplace_back(level, std::move(text));
    section s;
    s.level = level;
    s.heading_page = page_;
    for (std::size_t i = 0; i < stack_.size(); ++i) {
      if (i) s.heading_path += " > ";
      s.heading_path += stack_[i].second;
    }
    sections_.push_back(std::move(s));
  }

  document_format format_;
  int page_ = 1;
  std::vector<section> sections_;
  std::vector<std::pair<int, std::string>> stack_;
  block cur_;
  bool open_ = false;
  bool in_code_ = false;
  std::string fence_;
};

// ---- sentences and cutting ---------------------------------------------------------------------

bool is_space(char c) { return c == ' ' || c == '\n' || c == '\t'; }

bool is_abbreviation(std::string_view word) {
  static constexpr std::array<std::string_view, 30> abbrevs = {
      "al", "approx", "ca", "cf", "ch", "dr", "e.g", "eq", "eqs", "etc", "fig", "figs", "i.e", "incl", "mr",
      "mrs", "ms", "no", "nos", "pp", "prof", "ref", "refs", "resp", "sec", "st", "tab", "viz", "vol", "vs"};
  std::string lower;
  for (char c : word) lower.push_back(char(c >= 'A' && c <= 'Z' ? c + 32 : c));
  if (lower.size() == 1 && lower[0] >= 'a' && lower[0] <= 'z') return true;  // initials: "J. W. Lamb"
  return std::find(abbrevs.begin(), abbrevs.end(), lower) != abbrevs.end();
}

// [begin, end) of each sentence; the whitespace between sentences belongs to neither.
std::vector<std::pair<std::size_t, std::size_t>> sentences(std::string_view t) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  std::size_t begin = 0;
  while (begin < t.size() && is_space(t[begin])) ++begin;
  for (std::size_t i = begin; i < t.size(); ++i) {
    const char c = t[i];
    if (c != '.' && c != '!' && c != '?') continue;
    std::size_t end = i + 1;
    while (end < t.size() && (t[end] == ')' || t[end] == '"' || t[end] == '\'' || t[end] == ']')) ++end;
    if (t.substr(end, 3) == "\xE2\x80\x9D" || t.substr(end, 3) == "\xE2\x80\x99") end += 3;  // ” ’
    if (end < t.size() && !is_space(t[end])) continue;
    std::size_t next = end;
    while (next < t.size() && is_space(t[next])) ++next;
    if (next < t.size()) {
      const char n = t[next];
      if (n >= 'a' && n <= 'z') continue;  // "approx. six", not a new sentence
    }
    if (c == '.') {
      std::size_t w = i;
      while (w > begin && !is_space(t[w - 1])) --w;
      std::string_view word = t.substr(w, i - w);
      while (!word.empty() && (word.front() == '(' || word.front() == '"')) word.remove_prefix(1);
      if (is_abbreviation(word)) continue;
    }
    out.emplace_back(begin, end);
    begin = next;
    i = next == 0 ? 0 : next - 1;
  }
  std::size_t end = t.size();
  while (end > begin && is_space(t[end - 1])) --end;
  if (end > begin) out.emplace_back(begin, end);
  return out;
}

// Splits `text` into parts ≤ limit at spaces; a word longer than limit is cut at a code point.
void wrap_words(std::string_view text, std::size_t limit, std::vector<std::string>& out) {
  while (text.size() > limit) {
    std::size_t cut = limit;
    while (cut > 0 && !is_space(text[cut])) --cut;
    std::size_t next = cut;
    if (cut == 0) {  // one giant "word": cut it (the only case where a word is split)
      cut = detail::utf8_floor(text, limit);
      if (cut == 0) cut = limit;
      next = cut;
    }
    std::size_t end = cut;
    while (end > 0 && is_space(text[end - 1])) --end;
    if (end > 0) out.emplace_back(text.substr(0, end));
    while (next < text.size() && is_space(text[next])) ++next;
    text.remove_prefix(next);
  }
  if (!trim(text).empty()) out.emplace_back(text);
}

std::string join_lines(const std::vector<std::string>& lines, std::size_t from, std::size_t to) {
  std::string s;
  for (std::size_t i = from; i < to; ++i) {
    if (i > from) s += '\n';
    s += lines[i];
  }
  return s;
}

// Packs units (each ≤ limit, else pre-wrapped) into pieces ≤ limit; `header` starts every piece.
void pack_units(const std::vector<std::string>& units, const std::string& header, std::size_t limit,
                const block& b, std::vector<piece>& out) {
  std::string cur = header;
  bool has_body = false;
  auto flush = [&] {
    if (has_body) out.push_back(piece{cur, b.page, b.page, b.kind, false});
    cur = header;
    has_body = false;
  };
  for (const std::string& u : units) {
    const std::size_t extra = (cur.empty() ? 0 : 1) + u.size();
    if (has_body && cur.size() + extra > limit) flush();
    if (cur.size() + (cur.empty() ? 0 : 1) + u.size() > limit) {
      // a single unit too large even alone (with the header): wrap it at spaces
      std::vector<std::string> parts;
      const std::size_t room = limit > cur.size() + 1 + 16 ? limit - cur.size() - 1 : limit;
      wrap_words(u, room, parts);
      for (const std::string& p : parts) {
        if (has_body && cur.size() + 1 + p.size() > limit) flush();
        if (!cur.empty()) cur += '\n';
        cur += p;
        has_body = true;
      }
      continue;
    }
    if (!cur.empty()) cur += '\n';
    cur += u;
    has_body = true;
  }
  flush();
}

void cut_block(const block& b, std::size_t limit, std::vector<piece>& out) {
  if (b.kind == block_kind::paragraph) {
    const std::string text = join_lines(b.lines, 0, b.lines.size());
    if (text.size() <= limit) {
      out.push_back(piece{text, b.page, b.page, b.kind, false});
      return;
    }
    std::string cur;
    bool first = true;
    auto flush = [&] {
      if (cur.empty()) return;
      out.push_back(piece{cur, b.page, b.page, b.kind, !first});
      first = false;
      cur.clear();
    };
    for (auto [s, e] : sentences(text)) {
      std::string_view sentence(text.data() + s, e - s);
      if (!cur.empty() && cur.size() + 1 + sentence.size() > limit) flush();
      if (sentence.size() > limit) {
        std::vector<std::string> parts;
        wrap_words(sentence, limit, parts);
        for (std::string& p : parts) {
          flush();
          cur = std::move(p);
        }
        continue;
      }
      if (!cur.empty()) cur += ' ';
      cur += sentence;
    }
    flush();
    return;
  }
  const std::string whole = join_lines(b.lines, 0, b.lines.size());
  if (whole.size() <= limit) {
    out.push_back(piece{whole, b.page, b.page, b.kind, false});
    return;
  }
  std::vector<std::string> units;
  std::string header;
  if (b.kind == block_kind::table) {
    std::size_t body = 0;
    if (b.lines.size() >= 2 && is_table_separator(b.lines[1])) {
      header = join_lines(b.lines, 0, 2);
      body = 2;
      if (header.size() > limit / 2) header.clear(), body = 0;  // absurd header: do not repeat it
    }
    units.assign(b.lines.begin() + std::ptrdiff_t(body), b.lines.end());
  } else if (b.kind == block_kind::list) {
    for (const std::string& line : b.lines) {
      if (units.empty() || is_list_item(line)) units.push_back(line);
      else units.back() += "\n" + line;
    }
  } else {
    units = b.lines;
  }
  pack_units(units, header, limit, b, out);
}

// The last whole sentences of `text` (≤ max_chars in total), or "" when even the last one is longer.
std::string tail_sentences(std::string_view text, std::size_t max_chars) {
  const auto s = sentences(text);
  std::size_t from = s.size();
  while (from > 0 && s.back().second - s[from - 1].first <= max_chars) --from;
  if (from == s.size()) return {};
  return std::string(text.substr(s[from].first, s.back().second - s[from].first));
}

}  // namespace

int page_at(int page_start, std::span<const page_mark> marks, std::size_t offset) noexcept {
  int page = page_start;
  for (const page_mark& m : marks) {
    if (m.offset > offset) break;
    page = m.page;
  }
  return page;
}

std::vector<chunk> chunk_document(const parsed_document& doc, const chunk_options& options) {
  const std::size_t max_chars = std::max<std::size_t>(options.max_chars, 64);
  const std::size_t target = std::clamp<std::size_t>(options.target_chars, 1, max_chars);
  structure_reader reader(doc.format);
  for (const page_text& p : doc.pages) reader.read_page(p);
  std::vector<section> sections = reader.finish();

  std::vector<chunk> chunks;
  // `marks` hold offsets into `body`; the chunk's text is prefix + body.
  auto emit = [&](const section& s, const std::string& prefix, const std::string& body, int ps, int pe,
                  const std::vector<page_mark>& marks) {
    chunk c;
    c.ordinal = int(chunks.size());
    c.page_start = ps;
    c.page_end = pe;
    c.heading_path = s.heading_path;
    c.text = prefix + body;
    for (page_mark m : marks) {
      m.offset += std::uint32_t(prefix.size());
      c.page_marks.push_back(m);
    }
    chunks.push_back(std::move(c));
  };

  for (std::size_t si = 0; si < sections.size(); ++si) {
    const section& s = sections[si];
    // The heading path leads every chunk; a very deep or long one is cut so a body still fits.
    std::string prefix = s.heading_path;
    if (prefix.size() > max_chars / 3) prefix.resize(detail::utf8_floor(prefix, max_chars / 3));
    if (s.blocks.empty()) {
      // A heading without body: it lives on in its sub-sections' paths; a leaf one becomes a chunk of
      // its own so no text of the document is lost.
      const bool has_children = si + 1 < sections.size() && sections[si + 1].level > s.level;
      if (!has_children && !prefix.empty()) emit(s, "", prefix, s.heading_page, s.heading_page, {});
      continue;
    }
    if (!prefix.empty()) prefix += "\n\n";
    const std::size_t limit = max_chars - prefix.size();
    const std::size_t overlap = std::min(options.overlap_chars, limit / 4);
    const std::size_t piece_limit = limit - (overlap > 0 ? overlap + 2 : 0);

    std::vector<piece> pieces;
    for (const block& b : s.blocks) cut_block(b, piece_limit, pieces);

    // Pieces never span pages (blocks end at a page break), so a chunk's pages are those of its
    // pieces, in order: a mark is set wherever the next piece is on another page than the text so far.
    std::string body;
    std::vector<page_mark> marks;
    int ps = 0, pe = 0, page = 0;  // page: that of the end of `body` (0 = empty)
    const piece* last = nullptr;
    for (const piece& p : pieces) {
      const std::size_t sep = body.empty() ? 0 : (p.continues ? 1 : 2);
      if (!body.empty() && (prefix.size() + body.size() >= target || prefix.size() + body.size() + sep + p.text.size() > max_chars)) {
        emit(s, prefix, body, ps, pe, marks);
        std::string carry;
        if (overlap > 0 && last && last->kind == block_kind::paragraph) {
          carry = tail_sentences(last->text, overlap);
          if (carry.size() * 2 > body.size()) carry.clear();  // would repeat most of the chunk
        }
        body = carry;
        marks.clear();
        ps = pe = page = carry.empty() ? 0 : last->page_end;
      }
      if (!body.empty()) body += p.continues ? " " : "\n\n";
      if (page != 0 && p.page_start != page) marks.push_back({std::uint32_t(body.size()), p.page_start});
      body += p.text;
      page = p.page_end;
      ps = ps == 0 ? p.page_start : std::min(ps, p.page_start);
      pe = std::max(pe, p.page_end);
      last = &p;
    }
    if (!body.empty()) emit(s, prefix, body, ps, pe, marks);
  }
  return chunks;
}

}  // namespace llmaterial::rag
