// chunk_document: structure, limits, overlap and provenance, including the edge cases.
#include <gtest/gtest.h>

#include <cctype>
#include <set>
#include <string>

#include "llmaterial/rag/document.hpp"
#include "pdf_writer.hpp"

using namespace llmaterial::rag;

namespace {

parsed_document markdown(std::string text, std::string name = "doc.md") {
  parsed_document d;
  d.name = std::move(name);
  d.format = document_format::markdown;
  d.pages.push_back({1, std::move(text)});
  return d;
}

std::string sentence(int i) {
  return "Sentence number " + std::to_string(i) + " talks about the permittivity of material " + std::to_string(i) + ".";
}

// No chunk may cut a word: each chunk body starts and ends on a word boundary of the source.
void expect_whole_words(const std::vector<chunk>& chunks, const std::string& source) {
  for (const chunk& c : chunks) {
    const std::size_t body_at = c.heading_path.empty() ? 0 : c.heading_path.size() + 2;
    const std::string body = c.text.substr(body_at);
    std::size_t start = 0;
    while (start < body.size()) {
      std::size_t end = body.find_first_of(" \n", start);
      if (end == std::string::npos) end = body.size();
      const std::string word = body.substr(start, end - start);
      if (!word.empty()) { EXPECT_NE(source.find(word), std::string::npos) << "cut word '" << word << "'"; }
      start = end + 1;
    }
  }
}

}  // namespace

TEST(Chunker, EmptyDocumentHasNoChunks) {
  parsed_document d;
  EXPECT_TRUE(chunk_document(d).empty());
  EXPECT_TRUE(chunk_document(markdown("")).empty());
  EXPECT_TRUE(chunk_document(markdown("\n\n   \n")).empty());
}

TEST(Chunker, HeadingsStartChunksAndLeadTheirText) {
  const auto chunks = chunk_document(markdown("# Glass\n\nIntro to glass.\n\n## Soda-lime glass\n\nPermittivity 6.3.\n\n"
                                              "## Borosilicate\n\nPermittivity 4.4.\n\n# Plastics\n\nPTFE 2.05.\n"));
  ASSERT_EQ(chunks.size(), 4u);
  EXPECT_EQ(chunks[0].heading_path, "Glass");
  EXPECT_EQ(chunks[0].text, "Glass\n\nIntro to glass.");
  EXPECT_EQ(chunks[1].heading_path, "Glass > Soda-lime glass");
  EXPECT_EQ(chunks[1].text, "Glass > Soda-lime glass\n\nPermittivity 6.3.");
  EXPECT_EQ(chunks[2].heading_path, "Glass > Borosilicate");
  EXPECT_EQ(chunks[3].heading_path, "Plastics");
  for (std::size_t i = 0; i < chunks.size(); ++i) EXPECT_EQ(chunks[i].ordinal, int(i));
}

TEST(Chunker, SmallParagraphsArePackedTogether) {
  const auto chunks = chunk_document(markdown("One.\n\nTwo.\n\nThree.\n"));
  ASSERT_EQ(chunks.size(), 1u);
  EXPECT_EQ(chunks[0].text, "One.\n\nTwo.\n\nThree.");
  EXPECT_EQ(chunks[0].heading_path, "");
}

TEST(Chunker, HeadingsWithoutBody) {
  // a parent heading lives on in its children's path; a leaf heading without body keeps its own chunk
  const auto chunks = chunk_document(markdown("# A\n## B\n### C\nbody of C\n## D\n# E\n"));
  ASSERT_EQ(chunks.size(), 3u);
  EXPECT_EQ(chunks[0].text, "A > B > C\n\nbody of C");
  EXPECT_EQ(chunks[1].text, "A > D");
  EXPECT_EQ(chunks[2].text, "E");
  EXPECT_EQ(chunk_document(markdown("# Only a title\n")).size(), 1u);
}

TEST(Chunker, SetextHeadingsAndRules) {
  const auto chunks = chunk_document(markdown("Metals\n======\n\nConductors.\n\n---\n\nAluminium\n---------\n\nPEC-like.\n"));
  ASSERT_EQ(chunks.size(), 2u);
  EXPECT_EQ(chunks[0].text, "Metals\n\nConductors.");
  EXPECT_EQ(chunks[1].heading_path, "Metals > Aluminium");
}

TEST(Chunker, LongParagraphIsSplitAtSentencesWithOverlap) {
  std::string para;
  for (int i = 0; i < 60; ++i) para += (i ? " " : "") + sentence(i);
  const std::string doc = "# Long\n\n" + para + "\n";
  chunk_options opt;
  opt.target_chars = 500;
  opt.max_chars = 700;
  opt.overlap_chars = 150;
  const auto chunks = chunk_document(markdown(doc), opt);
  ASSERT_GT(chunks.size(), 4u);
  for (const chunk& c : chunks) {
    EXPECT_LE(c.text.size(), opt.max_chars);
    EXPECT_EQ(c.text.rfind("Long\n\n", 0), 0u);
    const std::string body = c.text.substr(6);
    EXPECT_EQ(body.rfind("Sentence number ", 0), 0u) << "does not start at a sentence: " << body.substr(0, 40);
    EXPECT_EQ(body.back(), '.') << "does not end at a sentence";
  }
  // overlap: each chunk after the first starts with the last sentence of the previous one
  for (std::size_t i = 1; i < chunks.size(); ++i) {
    const std::string prev = chunks[i - 1].text;
    const std::string first_sentence = chunks[i].text.substr(6, chunks[i].text.find('.', 6) - 6 + 1);
    EXPECT_NE(prev.find(first_sentence), std::string::npos) << "no overlap into chunk " << i;
    EXPECT_LE(first_sentence.size(), opt.overlap_chars);
  }
  // every sentence survives
  std::string all;
  for (const chunk& c : chunks) all += c.text + "\n";
  for (int i = 0; i < 60; ++i) EXPECT_NE(all.find(sentence(i)), std::string::npos) << i;
}

TEST(Chunker, AbbreviationsAndDecimalsAreNotSentenceEnds) {
  std::string para;
  for (int i = 0; i < 30; ++i) para += "Values e.g. 6.31 at approx. 60 GHz, cf. Fig. 3 by J. W. Lamb et al. in 1996 are used. ";
  chunk_options opt;
  opt.target_chars = 300;
  opt.max_chars = 400;
  opt.overlap_chars = 0;
  for (const chunk& c : chunk_document(markdown(para), opt)) {
    EXPECT_EQ(c.text.rfind("Values e.g. 6.31", 0), 0u) << c.text.substr(0, 60);
    EXPECT_EQ(c.text.substr(c.text.size() - 9), "are used.");
  }
}

TEST(Chunker, SentenceLongerThanAChunkIsCutBetweenWords) {
  std::string words;
  for (int i = 0; i < 400; ++i) words += "word" + std::to_string(i) + " ";
  chunk_options opt;
  opt.target_chars = 200;
  opt.max_chars = 300;
  opt.overlap_chars = 50;
  const auto chunks = chunk_document(markdown(words), opt);
  ASSERT_GT(chunks.size(), 5u);
  for (const chunk& c : chunks) EXPECT_LE(c.text.size(), opt.max_chars);
  expect_whole_words(chunks, words);
  std::string all;
  for (const chunk& c : chunks) all += " " + c.text + " ";
  for (int i = 0; i < 400; ++i) EXPECT_NE(all.find(" word" + std::to_string(i) + " "), std::string::npos) << i;
}

TEST(Chunker, WordLongerThanAChunkIsTheOnlyThingCut) {
  const std::string giant(1000, 'x');
  chunk_options opt;
  opt.target_chars = 200;
  opt.max_chars = 300;
  const auto chunks = chunk_document(markdown("before " + giant + " after"), opt);
  std::string all;
  for (const chunk& c : chunks) {
    EXPECT_LE(c.text.size(), opt.max_chars);
    all += c.text;
  }
  EXPECT_EQ(std::count(all.begin(), all.end(), 'x'), 1000);
}

TEST(Chunker, TableIsKeptWholeWhenItFits) {
  const std::string table = "| material | eps_r | tan d |\n|---|---|---|\n| porcelain | 6.0 | 0.01 |\n| PTFE | 2.05 | 0.0005 |";
  const auto chunks = chunk_document(markdown("# Data\n\nIntro sentence.\n\n" + table + "\n\nAfter the table.\n"));
  ASSERT_EQ(chunks.size(), 1u);
  EXPECT_NE(chunks[0].text.find(table), std::string::npos);
}

TEST(Chunker, LongTableIsSplitBetweenRowsWithTheHeaderRepeated) {
  std::string table = "| material | eps_r | source |\n| --- | --- | --- |\n";
  for (int i = 0; i < 120; ++i)
    table += "| material " + std::to_string(i) + " | " + std::to_string(2 + i % 7) + ".5 | handbook |\n";
  chunk_options opt;
  opt.target_chars = 600;
  opt.max_chars = 900;
  opt.overlap_chars = 100;
  const auto chunks = chunk_document(markdown("# Table\n\n" + table), opt);
  ASSERT_GT(chunks.size(), 3u);
  std::set<int> seen;
  for (const chunk& c : chunks) {
    EXPECT_LE(c.text.size(), opt.max_chars);
    EXPECT_EQ(c.text.rfind("Table\n\n| material | eps_r | source |\n| --- | --- | --- |\n| material ", 0), 0u)
        << c.text.substr(0, 120);
    std::size_t at = 0;
    while ((at = c.text.find("| material ", at + 1)) != std::string::npos) {
      if (!std::isdigit(static_cast<unsigned char>(c.text[at + 11]))) continue;  // the header row
      const std::size_t end = c.text.find('\n', at);
      const std::string row = c.text.substr(at, end == std::string::npos ? std::string::npos : end - at);
      EXPECT_EQ(row.back(), '|') << "row cut: " << row;
      seen.insert(std::stoi(row.substr(11)));
    }
  }
  EXPECT_EQ(seen.size(), 120u);
}

TEST(Chunker, ListsAreSplitBetweenItemsOnly) {
  std::string list;
  for (int i = 0; i < 80; ++i) list += "- item " + std::to_string(i) + " has a short description\n  that continues here\n";
  chunk_options opt;
  opt.target_chars = 400;
  opt.max_chars = 600;
  for (const chunk& c : chunk_document(markdown(list), opt)) {
    EXPECT_EQ(c.text.rfind("- item ", 0), 0u);
    EXPECT_EQ(c.text.substr(c.text.size() - 19), "that continues here");
  }
}

TEST(Chunker, CodeFencesAreBlocks) {
  const auto chunks = chunk_document(markdown("# Code\n\n```\n# not a heading\n| not | a table |\n```\n\ntext\n"));
  ASSERT_EQ(chunks.size(), 1u);
  EXPECT_EQ(chunks[0].heading_path, "Code");
  EXPECT_NE(chunks[0].text.find("# not a heading"), std::string::npos);
}

TEST(Chunker, CrlfInputIsHandled) {
  const auto chunks = chunk_document(markdown("# Title\r\n\r\nLine one.\r\nLine two.\r\n\r\n## Sub\r\n\r\nMore.\r\n"));
  ASSERT_EQ(chunks.size(), 2u);
  EXPECT_EQ(chunks[0].heading_path, "Title");
  EXPECT_EQ(chunks[0].text.find('\r'), std::string::npos);
  EXPECT_EQ(chunks[1].heading_path, "Title > Sub");
}

TEST(Chunker, UnicodeSurvives) {
  const std::string greek = "Die relative Permittivit\xC3\xA4t \xCE\xB5 und die Reflexion \xCF\x81 sowie \xCE\x93 f\xC3\xBCr Porzellan.";
  std::string text = "# \xCE\xB5 values\n\n";
  for (int i = 0; i < 40; ++i) text += greek + " ";
  chunk_options opt;
  opt.target_chars = 300;
  opt.max_chars = 400;
  const auto chunks = chunk_document(markdown(text), opt);
  ASSERT_GT(chunks.size(), 3u);
  for (const chunk& c : chunks) {
    EXPECT_EQ(c.heading_path, "\xCE\xB5 values");
    EXPECT_NE(c.text.find("\xCE\xB5 und"), std::string::npos);
    EXPECT_NE(c.text.find("\xCF\x81"), std::string::npos);
    EXPECT_NE(c.text.find("\xCE\x93"), std::string::npos);
    EXPECT_LE(c.text.size(), opt.max_chars);
  }
}

TEST(Chunker, OverlapNeverCrossesAHeading) {
  std::string a, b;
  for (int i = 0; i < 20; ++i) a += "Alpha sentence " + std::to_string(i) + " here. ";
  for (int i = 0; i < 20; ++i) b += "Beta sentence " + std::to_string(i) + " here. ";
  chunk_options opt;
  opt.target_chars = 200;
  opt.max_chars = 300;
  opt.overlap_chars = 120;
  const auto chunks = chunk_document(markdown("# A\n\n" + a + "\n\n# B\n\n" + b + "\n"), opt);
  bool in_b = false;
  for (const chunk& c : chunks) {
    if (c.heading_path == "B") {
      in_b = true;
      EXPECT_EQ(c.text.find("Alpha"), std::string::npos) << c.text;
    } else {
      EXPECT_FALSE(in_b);
      EXPECT_EQ(c.text.find("Beta"), std::string::npos) << c.text;
    }
  }
  EXPECT_TRUE(in_b);
  // the first chunk of B has no overlap at all
  for (const chunk& c : chunks)
    if (c.heading_path == "B") {
      EXPECT_EQ(c.text.rfind("B\n\nBeta sentence 0 here.", 0), 0u);
      break;
    }
}

TEST(Chunker, PdfPagesAreRecordedAndNumberedHeadingsRecognised) {
  parsed_document d;
  d.format = document_format::pdf;
  d.pages.push_back({1, "1 Introduction\n\nFirst page text.\n\n2 Ceramics\n\nPorcelain spans\nfive to seven."});
  d.pages.push_back({2, "Stoneware is similar.\n\n2.1 Alumina\n\nAlumina is 9.8."});
  d.pages.push_back({4, "3 Metals\n\nConductors."});
  const auto chunks = chunk_document(d);
  ASSERT_EQ(chunks.size(), 4u);
  EXPECT_EQ(chunks[0].heading_path, "1 Introduction");
  EXPECT_EQ(chunks[0].page_start, 1);
  EXPECT_EQ(chunks[1].heading_path, "2 Ceramics");
  EXPECT_EQ(chunks[1].page_start, 1);
  EXPECT_EQ(chunks[1].page_end, 2);  // the section runs over the page break
  EXPECT_NE(chunks[1].text.find("Stoneware"), std::string::npos);
  EXPECT_EQ(chunks[2].heading_path, "2 Ceramics > 2.1 Alumina");
  EXPECT_EQ(chunks[2].page_start, 2);
  EXPECT_EQ(chunks[3].heading_path, "3 Metals");
  EXPECT_EQ(chunks[3].page_start, 4);
  EXPECT_EQ(chunks[3].page_end, 4);
}

TEST(Chunker, PageMarksSayWhereTheTextMovesToTheNextPage) {
  parsed_document d;
  d.format = document_format::pdf;
  d.pages.push_back({3, "2 Ceramics\n\nPorcelain spans five to seven."});
  d.pages.push_back({4, "Stoneware is similar."});
  d.pages.push_back({6, "Earthenware is porous."});
  const auto chunks = chunk_document(d);
  ASSERT_EQ(chunks.size(), 1u);
  const chunk& c = chunks[0];
  EXPECT_EQ(c.page_start, 3);
  EXPECT_EQ(c.page_end, 6);
  ASSERT_EQ(c.page_marks.size(), 2u);
  const std::size_t stoneware = c.text.find("Stoneware"), earthenware = c.text.find("Earthenware");
  ASSERT_NE(stoneware, std::string::npos);
  EXPECT_EQ(c.page_marks[0].offset, stoneware);
  EXPECT_EQ(c.page_marks[0].page, 4);
  EXPECT_EQ(c.page_marks[1].offset, earthenware);
  EXPECT_EQ(c.page_marks[1].page, 6);
  EXPECT_EQ(page_at(c.page_start, c.page_marks, 0), 3);  // the heading path
  EXPECT_EQ(page_at(c.page_start, c.page_marks, c.text.find("Porcelain")), 3);
  EXPECT_EQ(page_at(c.page_start, c.page_marks, stoneware - 1), 3);
  EXPECT_EQ(page_at(c.page_start, c.page_marks, stoneware), 4);
  EXPECT_EQ(page_at(c.page_start, c.page_marks, earthenware + 3), 6);
  EXPECT_EQ(page_at(c.page_start, c.page_marks, c.text.size() + 100), 6);

  // One page: no marks. And a chunk that starts with overlap from the page before starts there.
  EXPECT_TRUE(chunk_document(markdown("# A\n\nOne page only.")).front().page_marks.empty());
  parsed_document long_doc;
  long_doc.format = document_format::pdf;
  std::string p1, p2;
  for (int i = 0; i < 30; ++i) p1 += sentence(i) + " ";
  for (int i = 30; i < 40; ++i) p2 += sentence(i) + " ";
  long_doc.pages.push_back({1, p1});
  long_doc.pages.push_back({2, p2});
  const auto parts = chunk_document(long_doc);
  ASSERT_GE(parts.size(), 2u);
  for (const chunk& part : parts) {
    for (std::size_t i = 0; i < part.page_marks.size(); ++i) {
      EXPECT_LT(part.page_marks[i].offset, part.text.size());
      if (i) { EXPECT_GT(part.page_marks[i].offset, part.page_marks[i - 1].offset); }
    }
    // Every sentence is cited on the page it was on.
    for (int i = 0; i < 40; ++i) {
      const std::size_t at = part.text.find("Sentence number " + std::to_string(i) + " ");
      if (at == std::string::npos) continue;
      EXPECT_EQ(page_at(part.page_start, part.page_marks, at), i < 30 ? 1 : 2) << "sentence " << i;
    }
  }
}

TEST(Chunker, ParsedPdfEndToEnd) {
  llmaterial::rag::testing::pdf_writer w;
  for (int p = 0; p < 5; ++p) {
    std::string para;
    for (int i = 0; i < 12; ++i) para += "Page " + std::to_string(p + 1) + " sentence " + std::to_string(i) + " about glass. ";
    auto lines = llmaterial::rag::testing::pdf_writer::wrap(para);
    lines.insert(lines.begin(), {std::to_string(p + 1) + " Section " + std::string(1, char('A' + p)), ""});
    w.add_text_page(lines);
  }
  const std::string pdf = w.finish();
  auto doc = parse_document(std::span(reinterpret_cast<const std::byte*>(pdf.data()), pdf.size()), "five.pdf");
  ASSERT_TRUE(doc) << doc.error().message;
  const auto chunks = chunk_document(*doc);
  ASSERT_EQ(chunks.size(), 5u);
  for (int p = 0; p < 5; ++p) {
    EXPECT_EQ(chunks[p].page_start, p + 1);
    EXPECT_EQ(chunks[p].page_end, p + 1);
    EXPECT_EQ(chunks[p].heading_path, std::to_string(p + 1) + " Section " + std::string(1, char('A' + p)));
    EXPECT_NE(chunks[p].text.find("Page " + std::to_string(p + 1) + " sentence 11"), std::string::npos);
  }
}

TEST(Chunker, DefaultsGiveReasonableSizes) {
  std::string text;
  for (int s = 0; s < 5; ++s) {
    text += "## Section " + std::to_string(s) + "\n\n";
    for (int p = 0; p < 8; ++p) {
      for (int i = 0; i < 4; ++i) text += sentence(s * 100 + p * 10 + i) + " ";
      text += "\n\n";
    }
  }
  const auto chunks = chunk_document(markdown(text));
  for (const chunk& c : chunks) {
    EXPECT_LE(c.text.size(), 1800u);
    EXPECT_GE(c.text.size(), 300u);
  }
}
