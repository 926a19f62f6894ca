#pragma once
// A tiny PDF 1.4 writer for tests and benchmarks: real PDFs (xref table, Helvetica with WinAnsi
// encoding, one uncompressed content stream per page) that poppler reads like any other, made at
// test time so no binary fixture is checked in.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace llmaterial::rag::testing {

class pdf_writer {
 public:
  /// A page of text lines (UTF-8; characters outside WinAnsi become '?'). "" is a blank line.
  /// Lines are set at 11 pt with 14 pt leading from the top margin; about 48 fit on a page.
  void add_text_page(const std::vector<std::string>& lines) {
    std::string c = "BT\n/F1 11 Tf\n14 TL\n72 740 Td\n";
    bool first = true;
    for (const std::string& line : lines) {
      if (!first) c += "T*\n";
      first = false;
      if (!line.empty()) c += "(" + escape(to_winansi(line)) + ") Tj\n";
    }
    c += "ET\n";
    pages_.push_back(std::move(c));
  }
  /// A page with no content at all.
  void add_empty_page() { pages_.emplace_back(); }
  /// A page with only a drawn, filled rectangle (vector graphics, no text).
  void add_drawing_page() { pages_.push_back("0.5 g\n72 400 300 200 re\nf\n0 G\n2 w\n72 300 m\n372 300 l\nS\n"); }

  std::size_t page_count() const { return pages_.size(); }

  /// The complete PDF; `title` (WinAnsi) goes into the Info dictionary when not empty.
  std::string finish(const std::string& title = {}) const {
    std::string out = "%PDF-1.4\n%\xE2\xE3\xCF\xD3\n";
    std::vector<std::size_t> offsets;
    auto object = [&](const std::string& body) {
      offsets.push_back(out.size());
      out += std::to_string(offsets.size()) + " 0 obj\n" + body + "\nendobj\n";
    };
    const std::size_t n = pages_.size();
    // 1 catalog, 2 pages, 3 font, 4 info, then (page, contents) pairs from 5.
    object("<< /Type /Catalog /Pages 2 0 R >>");
    std::string kids;
    for (std::size_t i = 0; i < n; ++i) kids += std::to_string(5 + 2 * i) + " 0 R ";
    object("<< /Type /Pages /Kids [ " + kids + "] /Count " + std::to_string(n) + " >>");
    object("<< /Type /Font /Subtype /Type1 /BaseFont /Helvetica /Encoding /WinAnsiEncoding >>");
    object("<< /Producer (llmaterial test pdf_writer)" +
           (title.empty() ? std::string() : " /Title (" + escape(to_winansi(title)) + ")") + " >>");
    for (std::size_t i = 0; i < n; ++i) {
      object("<< /Type /Page /Parent 2 0 R /MediaBox [0 0 612 792] /Resources << /Font << /F1 3 0 R >> >> "
             "/Contents " + std::to_string(6 + 2 * i) + " 0 R >>");
      object("<< /Length " + std::to_string(pages_[i].size()) + " >>\nstream\n" + pages_[i] + "\nendstream");
    }
    const std::size_t xref = out.size();
    out += "xref\n0 " + std::to_string(offsets.size() + 1) + "\n0000000000 65535 f \n";
    char line[32];
    for (std::size_t off : offsets) {
      std::snprintf(line, sizeof line, "%010zu 00000 n \n", off);
      out += line;
    }
    out += "trailer\n<< /Size " + std::to_string(offsets.size() + 1) + " /Root 1 0 R /Info 4 0 R >>\nstartxref\n" +
           std::to_string(xref) + "\n%%EOF\n";
    return out;
  }

  /// Greedy word wrap to lines of at most `width` characters (for filling pages with prose).
  static std::vector<std::string> wrap(std::string_view text, std::size_t width = 80) {
    std::vector<std::string> lines;
    std::string cur;
    std::size_t i = 0;
    while (i < text.size()) {
      while (i < text.size() && text[i] == ' ') ++i;
      std::size_t j = text.find(' ', i);
      if (j == std::string_view::npos) j = text.size();
      if (j > i) {
        std::string_view word = text.substr(i, j - i);
        if (!cur.empty() && cur.size() + 1 + word.size() > width) {
          lines.push_back(std::move(cur));
          cur.clear();
        }
        if (!cur.empty()) cur += ' ';
        cur += word;
      }
      i = j;
    }
    if (!cur.empty()) lines.push_back(std::move(cur));
    return lines;
  }

 private:
  static std::string to_winansi(std::string_view utf8) {
    std::string out;
    for (std::size_t i = 0; i < utf8.size();) {
      const auto b = static_cast<unsigned char>(utf8[i]);
      std::uint32_t cp = b;
      int len = 1;
      if (b >= 0xF0) { len = 4; cp = b & 0x07; }
      else if (b >= 0xE0) { len = 3; cp = b & 0x0F; }
      else if (b >= 0xC0) { len = 2; cp = b & 0x1F; }
      for (int k = 1; k < len && i + k < utf8.size(); ++k) cp = (cp << 6) | (static_cast<unsigned char>(utf8[i + k]) & 0x3F);
      i += len;
      if (cp < 0x80 || (cp >= 0xA0 && cp <= 0xFF)) { out.push_back(char(cp)); continue; }
      static constexpr std::uint32_t specials[][2] = {
          {0x20AC, 0x80}, {0x201A, 0x82}, {0x201E, 0x84}, {0x2026, 0x85}, {0x2020, 0x86}, {0x2021, 0x87},
          {0x2030, 0x89}, {0x0160, 0x8A}, {0x2039, 0x8B}, {0x0152, 0x8C}, {0x017D, 0x8E}, {0x2018, 0x91},
          {0x2019, 0x92}, {0x201C, 0x93}, {0x201D, 0x94}, {0x2022, 0x95}, {0x2013, 0x96}, {0x2014, 0x97},
          {0x2122, 0x99}, {0x0161, 0x9A}, {0x203A, 0x9B}, {0x0153, 0x9C}, {0x017E, 0x9E}, {0x0178, 0x9F}};
      char mapped = '?';
      for (const auto& s : specials)
        if (s[0] == cp) mapped = char(s[1]);
      out.push_back(mapped);
    }
    return out;
  }
  static std::string escape(const std::string& s) {
    std::string out;
    for (char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      if (ch == '(' || ch == ')' || ch == '\\') { out += '\\'; out += ch; }
      else if (c >= 0x80 || c < 0x20) {
        char oct[8];
        std::snprintf(oct, sizeof oct, "\\%03o", c);
        out += oct;
      } else out += ch;
    }
    return out;
  }

  std::vector<std::string> pages_;
};

}  // namespace llmaterial::rag::testing
