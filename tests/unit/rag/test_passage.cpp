// passage_of: the matched passage of a hit from FTS5 highlight() output (rag/src/passage.hpp).
#include <gtest/gtest.h>

#include <string>

#include "../../../rag/src/passage.hpp"

using namespace llmaterial::rag;
using llmaterial::rag::detail::passage_of;

namespace {

// The text with the given words wrapped in highlight()'s markers, as FTS5 returns it.
std::string highlighted(std::string text, const std::vector<std::string>& words) {
  std::string out;
  std::size_t i = 0;
  while (i < text.size()) {
    bool marked = false;
    for (const auto& w : words) {
      if (text.compare(i, w.size(), w) == 0 && (i == 0 || text[i - 1] == ' ')) {
        out += detail::k_mark_open + w + detail::k_mark_close;
        i += w.size();
        marked = true;
        break;
      }
    }
    if (!marked) out += text[i++];
  }
  return out;
}

stored_chunk chunk_of(std::string text) {
  stored_chunk c;
  c.text = std::move(text);
  c.page_start = 5;
  return c;
}

}  // namespace

TEST(Passage, TheRunWithMostDistinctTermsWinsOverAnEarlierSingleOne) {
  std::string text = "Glass appears here once. ";
  for (int i = 0; i < 20; ++i) text += "Filler words without any of the terms at all. ";
  const std::size_t run = text.size();
  text += "Soda-lime glass has permittivity 6.3 at 60 GHz, a strong reflection.";
  for (int i = 0; i < 5; ++i) text += " More filler after it.";
  stored_chunk c = chunk_of(text);
  c.page_marks = {{std::uint32_t(run), 6}};
  const auto p = passage_of(c, highlighted(text, {"Glass", "glass", "permittivity", "reflection"}), 120);
  EXPECT_TRUE(p.matched);
  EXPECT_EQ(p.offset, text.find("glass has"));
  EXPECT_EQ(p.page, 6);
  EXPECT_NE(p.text.find("**glass** has **permittivity** 6.3"), std::string::npos) << p.text;
  EXPECT_EQ(p.text.rfind("…", 0), 0u) << p.text;                    // cut at the start
  EXPECT_EQ(p.text.substr(p.text.size() - 3), "…") << p.text;       // and at the end
  EXPECT_LE(p.text.size(), 120u + 6 + 4 * 4);                        // width + ellipses + marks
  EXPECT_EQ(p.text.find("Glass appears"), std::string::npos);
}

TEST(Passage, WindowsEndOnWholeWordsAndWholeCharacters) {
  std::string text;
  for (int i = 0; i < 30; ++i) text += "ε_r ≈ 6 für Glas ";
  const auto p = passage_of(chunk_of(text), highlighted(text, {"Glas"}), 50);
  ASSERT_TRUE(p.matched);
  // Every byte sequence of the passage is valid UTF-8: no code point was cut.
  const std::string body = p.text;
  for (std::size_t i = 0; i < body.size();) {
    const unsigned char c = static_cast<unsigned char>(body[i]);
    const std::size_t n = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : 4;
    ASSERT_LE(i + n, body.size());
    for (std::size_t k = 1; k < n; ++k) ASSERT_EQ(static_cast<unsigned char>(body[i + k]) & 0xC0, 0x80) << body;
    i += n;
  }
  EXPECT_EQ(p.text.find("**Glas** "), p.text.find("**Glas**"));  // whole word marked
}

TEST(Passage, NoMatchOrInconsistentMarkupGivesTheOpening) {
  const std::string text = "Heading\n\nFirst line of the chunk.\nSecond line.";
  const auto none = passage_of(chunk_of(text), "", 240);
  EXPECT_FALSE(none.matched);
  EXPECT_EQ(none.page, 5);
  EXPECT_EQ(none.offset, 0u);
  EXPECT_EQ(none.text, "Heading  First line of the chunk. Second line.");  // newlines as spaces, nothing cut

  // Markers around text that is not the chunk's (or unbalanced ones) are not trusted.
  const auto other = passage_of(chunk_of(text), std::string("Other ") + detail::k_mark_open + "text" + detail::k_mark_close, 240);
  EXPECT_FALSE(other.matched);
  EXPECT_EQ(other.text.find("**"), std::string::npos);
  const auto unbalanced = passage_of(chunk_of(text), std::string(1, detail::k_mark_open) + text, 240);
  EXPECT_FALSE(unbalanced.matched);
}

TEST(Passage, AMatchCutByTheWindowEndIsClosed) {
  const std::string text = "alpha " + std::string(40, 'x') + " beta gammalongword";
  const auto p = passage_of(chunk_of(text), highlighted(text, {"alpha", "gammalongword"}), 16);
  ASSERT_TRUE(p.matched);
  // Marks always come in pairs.
  std::size_t count = 0;
  for (std::size_t at = p.text.find("**"); at != std::string::npos; at = p.text.find("**", at + 2)) ++count;
  EXPECT_EQ(count % 2, 0u) << p.text;
  EXPECT_NE(p.text.find("**alpha**"), std::string::npos) << p.text;
}
