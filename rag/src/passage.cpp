// The matched passage of a hit (passage.hpp).
#include "passage.hpp"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

namespace llmaterial::rag::detail {
namespace {

bool is_continuation(char c) { return (static_cast<unsigned char>(c) & 0xC0) == 0x80; }
bool is_space(char c) { return c == ' ' || c == '\n' || c == '\t'; }

std::string lower_ascii(std::string_view s) {
  std::string o(s);
  for (char& c : o)
    if (c >= 'A' && c <= 'Z') c = char(c - 'A' + 'a');
  return o;
}

// The window [start, end) of at most `width` bytes that starts a little before `anchor`, on a word
// and UTF-8 boundary, and ends on one.
std::pair<std::size_t, std::size_t> window(std::string_view text, std::size_t anchor, std::size_t width) {
  std::size_t start = anchor > width / 4 ? anchor - width / 4 : 0;
  if (start > 0) {
    // Begin at the first word that starts at or after `start` (unless that skips past the anchor).
    std::size_t s = start;
    while (s < anchor && !is_space(text[s - 1])) ++s;
    start = s < anchor ? s : start;
    while (start > 0 && is_continuation(text[start])) --start;
  }
  std::size_t end = std::min(text.size(), start + width);
  if (end < text.size()) {
    std::size_t e = end;
    while (e > anchor && !is_space(text[e])) --e;  // end before a word that would be cut
    end = e > anchor ? e : end;
    while (end < text.size() && is_continuation(text[end])) ++end;
  }
  return {start, end};
}

}  // namespace

matched_passage passage_of(const stored_chunk& chunk, std::string_view highlighted, std::size_t width) {
  const std::string_view text = chunk.text;
  width = std::max<std::size_t>(width, 16);
  // Matched spans, in offsets of the plain text.
  std::vector<std::pair<std::size_t, std::size_t>> spans;
  bool consistent = !highlighted.empty();
  if (consistent) {
    std::size_t plain = 0, open = 0;
    bool inside = false;
    for (char c : highlighted) {
      if (c == k_mark_open) {
        if (inside) consistent = false;
        inside = true;
        open = plain;
      } else if (c == k_mark_close) {
        if (!inside) consistent = false;
        inside = false;
        if (plain > open) spans.emplace_back(open, plain);
      } else {
        if (plain >= text.size() || text[plain] != c) {
          consistent = false;
          break;
        }
        ++plain;
      }
    }
    consistent = consistent && !inside && plain == text.size();
  }
  if (!consistent) spans.clear();

  matched_passage p;
  std::size_t anchor = 0;
  if (!spans.empty()) {
    // The run with the most distinct terms that fits in three quarters of the window (the rest is
    // context before it); the earliest such run on a tie.
    std::size_t best = 0, best_count = 0;
    for (std::size_t i = 0; i < spans.size(); ++i) {
      std::vector<std::string> seen;
      for (std::size_t j = i; j < spans.size() && spans[j].second <= spans[i].first + width * 3 / 4; ++j) {
        std::string key = lower_ascii(text.substr(spans[j].first, spans[j].second - spans[j].first));
        if (std::find(seen.begin(), seen.end(), key) == seen.end()) seen.push_back(std::move(key));
      }
      if (seen.size() > best_count) best_count = seen.size(), best = i;
    }
    anchor = spans[best].first;
    p.matched = true;
  }
  const auto [start, end] = window(text, anchor, width);
  p.offset = anchor;
  p.page = page_at(chunk.page_start, chunk.page_marks, anchor);
  if (start > 0) p.text = "…";
  std::size_t next = 0;  // first span not yet passed
  while (next < spans.size() && spans[next].second <= start) ++next;
  for (std::size_t i = start; i < end;) {
    if (next < spans.size() && spans[next].first <= i) {
      const std::size_t b = std::max(i, spans[next].first), e = std::min(end, spans[next].second);
      p.text += "**";
      p.text.append(text.substr(b, e - b));
      p.text += "**";
      i = e;
      ++next;
      continue;
    }
    const std::size_t stop = next < spans.size() ? std::min(end, spans[next].first) : end;
    for (; i < stop; ++i) p.text += text[i] == '\n' || text[i] == '\t' ? ' ' : text[i];
  }
  if (end < text.size()) p.text += "…";
  return p;
}

}  // namespace llmaterial::rag::detail
