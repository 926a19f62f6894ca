// parse_document: format sniffing, PDF pages via poppler (PDFs written at test time), Markdown and
// text, normalisation, content hashes and every refusal.
#include <gtest/gtest.h>

#include <string>

#include "llmaterial/rag/document.hpp"
#include "pdf_writer.hpp"

using namespace llmaterial::rag;
using llmaterial::rag::testing::pdf_writer;

namespace {

std::span<const std::byte> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::byte*>(s.data()), s.size()};
}

parsed_document parse_ok(const std::string& data, const std::string& name) {
  auto r = parse_document(bytes_of(data), name);
  EXPECT_TRUE(r.has_value()) << (r ? "" : r.error().message);
  return r ? *r : parsed_document{};
}

std::string three_page_pdf() {
  pdf_writer w;
  w.add_text_page({"1 Introduction", "", "Porcelain is a ceramic with a relative permittivity near 6 at 60 GHz."});
  w.add_text_page({"2 Glass", "", "Soda-lime glass has a permittivity of about 6.3; borosilicate is lower."});
  w.add_text_page({"3 Plastics", "", "PTFE is at 2.05 and HDPE at 2.34 (caf\xC3\xA9 menus are laminated)."});
  return w.finish("Dielectric notes");
}

}  // namespace

TEST(ErrorKind, NamesEveryKind) {
  EXPECT_STREQ(to_string(error_kind::no_text), "no_text");
  EXPECT_STREQ(to_string(error_kind::mismatch), "mismatch");
  EXPECT_STREQ(to_string(error_kind::unsupported_format), "unsupported_format");
  EXPECT_STREQ(to_string(document_format::pdf), "pdf");
  EXPECT_STREQ(to_string(document_format::markdown), "markdown");
}

TEST(ContentHash, IsSha256OfTheRawBytes) {
  EXPECT_EQ(parse_ok("abc", "a.txt").content_hash,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  // 56 bytes: the length no longer fits the first block (padding edge case of FIPS 180-4)
  EXPECT_EQ(parse_ok("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq", "b.txt").content_hash,
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const std::string million(1000000, 'a');
  EXPECT_EQ(parse_ok(million, "c.txt").content_hash,
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // a CRLF copy has other bytes, so another hash, though the text normalises the same
  EXPECT_NE(parse_ok("x\r\ny", "d.txt").content_hash, parse_ok("x\ny", "d.txt").content_hash);
}

TEST(ParsePdf, KeepsPageNumbersAndTitle) {
  const parsed_document d = parse_ok(three_page_pdf(), "notes.pdf");
  EXPECT_EQ(d.format, document_format::pdf);
  EXPECT_EQ(d.title, "Dielectric notes");
  EXPECT_EQ(d.page_count, 3);
  ASSERT_EQ(d.pages.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(d.pages[i].page, i + 1);
  EXPECT_NE(d.pages[0].text.find("Porcelain is a ceramic"), std::string::npos);
  EXPECT_NE(d.pages[1].text.find("Soda-lime glass"), std::string::npos);
  EXPECT_NE(d.pages[2].text.find("caf\xC3\xA9"), std::string::npos);  // WinAnsi é → UTF-8
  EXPECT_TRUE(d.warnings.empty());
}

TEST(ParsePdf, UntitledPdfIsNamedAfterTheFile) {
  pdf_writer w;
  w.add_text_page({"Just one line."});
  EXPECT_EQ(parse_ok(w.finish(), "plain.pdf").title, "plain.pdf");
}

TEST(ParsePdf, TextlessPagesAreSkippedWithAWarning) {
  pdf_writer w;
  w.add_text_page({"Page one."});
  w.add_drawing_page();
  w.add_text_page({"Page three."});
  const parsed_document d = parse_ok(w.finish(), "mixed.pdf");
  EXPECT_EQ(d.page_count, 3);
  ASSERT_EQ(d.pages.size(), 2u);
  EXPECT_EQ(d.pages[0].page, 1);
  EXPECT_EQ(d.pages[1].page, 3);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].find("page 2 of 3"), std::string::npos) << d.warnings[0];
}

TEST(ParsePdf, NoExtractableTextIsReportedAsSuch) {
  pdf_writer w;
  w.add_empty_page();
  w.add_drawing_page();
  auto r = parse_document(bytes_of(w.finish()), "scan.pdf");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::no_text);
  EXPECT_NE(r.error().message.find("scan.pdf"), std::string::npos);
  EXPECT_NE(r.error().message.find("none of its 2 pages"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("OCR"), std::string::npos);
}

TEST(ParsePdf, TruncatedOrGarbagePdfIsInvalid) {
  const std::string pdf = three_page_pdf();
  for (const std::string& broken : {pdf.substr(0, pdf.size() / 2), pdf.substr(0, 40),
                                    std::string("%PDF-1.4\nthis is no PDF body at all\n")}) {
    auto r = parse_document(bytes_of(broken), "broken.pdf");
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().kind, error_kind::invalid_document);
    EXPECT_NE(r.error().message.find("broken.pdf"), std::string::npos);
    EXPECT_NE(r.error().message.find(std::to_string(broken.size()) + " bytes"), std::string::npos) << r.error().message;
  }
  auto named = parse_document(bytes_of(std::string("hello, not a pdf")), "fake.pdf");
  ASSERT_FALSE(named);
  EXPECT_EQ(named.error().kind, error_kind::invalid_document);
  EXPECT_NE(named.error().message.find("%PDF-"), std::string::npos);
}

TEST(ParseDocument, OtherFormatsAreRefusedClearly) {
  const std::string docx = std::string("PK\x03\x04\x14\x00\x06\x00", 8) + "[Content_Types].xml";
  auto r = parse_document(bytes_of(docx), "report.docx");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::unsupported_format);
  EXPECT_NE(r.error().message.find("'report.docx': not PDF, Markdown or plain text"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("ZIP"), std::string::npos);

  const std::string png = std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16);
  auto p = parse_document(bytes_of(png), "photo.png");
  ASSERT_FALSE(p);
  EXPECT_EQ(p.error().kind, error_kind::unsupported_format);
  EXPECT_NE(p.error().message.find("PNG"), std::string::npos);

  auto bin = parse_document(bytes_of(std::string("abc\0def\0", 8)), "blob.dat");
  ASSERT_FALSE(bin);
  EXPECT_EQ(bin.error().kind, error_kind::unsupported_format);

  auto html = parse_document(bytes_of(std::string("<!DOCTYPE html><html><body>x</body></html>")), "page.txt");
  ASSERT_FALSE(html);
  EXPECT_EQ(html.error().kind, error_kind::unsupported_format);
}

TEST(ParseDocument, EmptyOrBlankTextHasNoText) {
  for (const std::string& s : {std::string(), std::string("  \r\n\t\n"), std::string("\xEF\xBB\xBF")}) {
    auto r = parse_document(bytes_of(s), "empty.txt");
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().kind, error_kind::no_text);
    EXPECT_NE(r.error().message.find("empty.txt"), std::string::npos);
  }
}

TEST(ParseDocument, MarkdownByExtensionOrHeadings) {
  const parsed_document a = parse_ok("Some notes\n", "notes.md");
  EXPECT_EQ(a.format, document_format::markdown);
  EXPECT_EQ(a.title, "notes.md");
  const parsed_document b = parse_ok("intro line\n\n# Glass\n\ntext\n", "notes.txt");
  EXPECT_EQ(b.format, document_format::markdown);
  EXPECT_EQ(b.title, "Glass");
  const parsed_document c = parse_ok("| a | b |\n|---|---|\n| 1 | 2 |\n", "table.txt");
  EXPECT_EQ(c.format, document_format::markdown);
  const parsed_document d = parse_ok("Plain words.\n#hashtag is not a heading\n", "plain.txt");
  EXPECT_EQ(d.format, document_format::text);
  EXPECT_EQ(d.title, "plain.txt");
  ASSERT_EQ(d.pages.size(), 1u);
  EXPECT_EQ(d.pages[0].page, 1);
  const parsed_document e = parse_ok("Ceramics\n========\n\nbody\n", "x.markdown");
  EXPECT_EQ(e.title, "Ceramics");
}

TEST(ParseDocument, NormalisesText) {
  const std::string in =
      "\xEF\xBB\xBF"                          // BOM
      "First\r\nsecond  line\twith   tabs\r"  // CRLF, lone CR, space runs, tab
      "e\xEF\xAC\x83" "cient \xEF\xAC\x82ow \xEF\xAC\x81ne\n"  // ligatures ﬃ ﬂ ﬁ
      "permit-\ntivity is high\n"             // hyphenated line break
      "soft\xC2\xADhyphen and\xC2\xA0nbsp\n"  // soft hyphen, no-break space
      "cafe\xCC\x81 \xE2\x80\x8Bzero\n"       // e + combining acute, zero-width space
      "\n\n\n\nafter blanks   \n";
  const parsed_document d = parse_ok(in, "n.txt");
  ASSERT_EQ(d.pages.size(), 1u);
  EXPECT_EQ(d.pages[0].text,
            "First\nsecond line with tabs\nefficient flow fine\npermittivity is high\nsofthyphen and nbsp\n"
            "caf\xC3\xA9 zero\n\nafter blanks");
}

TEST(ParseDocument, UnicodeSurvives) {
  const parsed_document d = parse_ok("Relative permittivity \xCE\xB5 = 6, reflectance \xCF\x81, \xCE\x93 = 0.41\n", "g.txt");
  EXPECT_NE(d.pages[0].text.find("\xCE\xB5 = 6"), std::string::npos);
  EXPECT_NE(d.pages[0].text.find("\xCF\x81"), std::string::npos);
  EXPECT_NE(d.pages[0].text.find("\xCE\x93"), std::string::npos);
}

TEST(ParseDocument, StrayLatin1BytesAreRepairedWithAWarning) {
  const parsed_document d = parse_ok("Caf\xE9 na\xEFve, \xCE\xB5 stays\n", "latin.txt");
  EXPECT_EQ(d.pages[0].text, "Caf\xC3\xA9 na\xC3\xAFve, \xCE\xB5 stays");
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].find("offset 3"), std::string::npos) << d.warnings[0];
}

TEST(ParseDocument, MostlyInvalidUtf8IsInvalid) {
  std::string s;
  for (int i = 0; i < 200; ++i) s += "a\xC3";
  auto r = parse_document(bytes_of(s), "bad.txt");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_document);
  EXPECT_NE(r.error().message.find("offset 1"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("UTF-8"), std::string::npos);
}
