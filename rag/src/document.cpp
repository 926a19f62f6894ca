#include <algorithm>
#include <array>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <poppler-document.h>
#include <poppler-global.h>
#include <poppler-page.h>

#include "llmaterial/rag/document.hpp"
#include "llmaterial/rag/sha256.hpp"
#include "text_util.hpp"

namespace llmaterial::rag {

const char* to_string(document_format f) noexcept {
  switch (f) {
    case document_format::pdf: return "pdf";
    case document_format::markdown: return "markdown";
    case document_format::text: return "text";
  }
  return "text";
}

namespace {

using detail::append_utf8;
using detail::decode_utf8;

struct composition {
  char32_t base, mark, composed;
};
// Canonical compositions of Latin-1, Latin Extended-A and Greek letters (from Unicode's
// decomposition data): PDFs sometimes emit "e" + U+0301 where the reader expects "é".
constexpr composition k_compositions[] = {
{0x41,0x300,0xC0},
{0x41,0x301,0xC1},
{0x41,0x302,0xC2},
{0x41,0x303,0xC3},
{0x41,0x304,0x100},
{0x41,0x306,0x102},
{0x41,0x308,0xC4},
{0x41,0x30A,0xC5},
{0x41,0x328,0x104},
{0x43,0x301,0x106},
{0x43,0x302,0x108},
{0x43,0x307,0x10A},
{0x43,0x30C,0x10C},
{0x43,0x327,0xC7},
{0x44,0x30C,0x10E},
{0x45,0x300,0xC8},
{0x45,0x301,0xC9},
{0x45,0x302,0xCA},
{0x45,0x304,0x112},
{0x45,0x306,0x114},
{0x45,0x307,0x116},
{0x45,0x308,0xCB},
{0x45,0x30C,0x11A},
{0x45,0x328,0x118},
{0x47,0x302,0x11C},
{0x47,0x306,0x11E},
{0x47,0x307,0x120},
{0x47,0x327,0x122},
{0x48,0x302,0x124},
{0x49,0x300,0xCC},
{0x49,0x301,0xCD},
{0x49,0x302,0xCE},
{0x49,0x303,0x128},
{0x49,0x304,0x12A},
{0x49,0x306,0x12C},
{0x49,0x307,0x130},
{0x49,0x308,0xCF},
{0x49,0x328,0x12E},
{0x4A,0x302,0x134},
{0x4B,0x327,0x136},
{0x4C,0x301,0x139},
{0x4C,0x30C,0x13D},
{0x4C,0x327,0x13B},
{0x4E,0x301,0x143},
{0x4E,0x303,0xD1},
{0x4E,0x30C,0x147},
{0x4E,0x327,0x145},
{0x4F,0x300,0xD2},
{0x4F,0x301,0xD3},
{0x4F,0x302,0xD4},
{0x4F,0x303,0xD5},
{0x4F,0x304,0x14C},
{0x4F,0x306,0x14E},
{0x4F,0x308,0xD6},
{0x4F,0x30B,0x150},
{0x52,0x301,0x154},
{0x52,0x30C,0x158},
{0x52,0x327,0x156},
{0x53,0x301,0x15A},
{0x53,0x302,0x15C},
{0x53,0x30C,0x160},
{0x53,0x327,0x15E},
{0x54,0x30C,0x164},
{0x54,0x327,0x162},
{0x55,0x300,0xD9},
{0x55,0x301,0xDA},
{0x55,0x302,0xDB},
{0x55,0x303,0x168},
{0x55,0x304,0x16A},
{0x55,0x306,0x16C},
{0x55,0x308,0xDC},
{0x55,0x30A,0x16E},
{0x55,0x30B,0x170},
{0x55,0x328,0x172},
{0x57,0x302,0x174},
{0x59,0x301,0xDD},
{0x59,0x302,0x176},
{0x59,0x308,0x178},
{0x5A,0x301,0x179},
{0x5A,0x307,0x17B},
{0x5A,0x30C,0x17D},
{0x61,0x300,0xE0},
{0x61,0x301,0xE1},
{0x61,0x302,0xE2},
{0x61,0x303,0xE3},
{0x61,0x304,0x101},
{0x61,0x306,0x103},
{0x61,0x308,0xE4},
{0x61,0x30A,0xE5},
{0x61,0x328,0x105},
{0x63,0x301,0x107},
{0x63,0x302,0x109},
{0x63,0x307,0x10B},
{0x63,0x30C,0x10D},
{0x63,0x327,0xE7},
{0x64,0x30C,0x10F},
{0x65,0x300,0xE8},
{0x65,0x301,0xE9},
{0x65,0x302,0xEA},
{0x65,0x304,0x113},
{0x65,0x306,0x115},
{0x65,0x307,0x117},
{0x65,0x308,0xEB},
{0x65,0x30C,0x11B},
{0x65,0x328,0x119},
{0x67,0x302,0x11D},
{0x67,0x306,0x11F},
{0x67,0x307,0x121},
{0x67,0x327,0x123},
{0x68,0x302,0x125},
{0x69,0x300,0xEC},
{0x69,0x301,0xED},
{0x69,0x302,0xEE},
{0x69,0x303,0x129},
{0x69,0x304,0x12B},
{0x69,0x306,0x12D},
{0x69,0x308,0xEF},
{0x69,0x328,0x12F},
{0x6A,0x302,0x135},
{0x6B,0x327,0x137},
{0x6C,0x301,0x13A},
{0x6C,0x30C,0x13E},
{0x6C,0x327,0x13C},
{0x6E,0x301,0x144},
{0x6E,0x303,0xF1},
{0x6E,0x30C,0x148},
{0x6E,0x327,0x146},
{0x6F,0x300,0xF2},
{0x6F,0x301,0xF3},
{0x6F,0x302,0xF4},
{0x6F,0x303,0xF5},
{0x6F,0x304,0x14D},
{0x6F,0x306,0x14F},
{0x6F,0x308,0xF6},
{0x6F,0x30B,0x151},
{0x72,0x301,0x155},
{0x72,0x30C,0x159},
{0x72,0x327,0x157},
{0x73,0x301,0x15B},
{0x73,0x302,0x15D},
{0x73,0x30C,0x161},
{0x73,0x327,0x15F},
{0x74,0x30C,0x165},
{0x74,0x327,0x163},
{0x75,0x300,0xF9},
{0x75,0x301,0xFA},
{0x75,0x302,0xFB},
{0x75,0x303,0x169},
{0x75,0x304,0x16B},
{0x75,0x306,0x16D},
{0x75,0x308,0xFC},
{0x75,0x30A,0x16F},
{0x75,0x30B,0x171},
{0x75,0x328,0x173},
{0x77,0x302,0x175},
{0x79,0x301,0xFD},
{0x79,0x302,0x177},
{0x79,0x308,0xFF},
{0x7A,0x301,0x17A},
{0x7A,0x307,0x17C},
{0x7A,0x30C,0x17E},
{0x391,0x301,0x386},
{0x395,0x301,0x388},
{0x397,0x301,0x389},
{0x399,0x301,0x38A},
{0x399,0x308,0x3AA},
{0x39F,0x301,0x38C},
{0x3A5,0x301,0x38E},
{0x3A5,0x308,0x3AB},
{0x3A9,0x301,0x38F},
{0x3B1,0x301,0x3AC},
{0x3B5,0x301,0x3AD},
{0x3B7,0x301,0x3AE},
{0x3B9,0x301,0x3AF},
{0x3B9,0x308,0x3CA},
{0x3BF,0x301,0x3CC},
{0x3C5,0x301,0x3CD},
{0x3C5,0x308,0x3CB},
{0x3C9,0x301,0x3CE},
{0x3CA,0x301,0x390},
{0x3CB,0x301,0x3B0}
};

char32_t compose(char32_t base, char32_t mark) noexcept {
  const auto* end = std::end(k_compositions);
  const auto* it = std::lower_bound(std::begin(k_compositions), end, composition{base, mark, 0},
                                    [](const composition& a, const composition& b) {
                                      return a.base != b.base ? a.base < b.base : a.mark < b.mark;
                                    });
  return (it != end && it->base == base && it->mark == mark) ? it->composed : 0;
}

bool ends_with_ci(std::string_view s, std::string_view suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i) {
    const char a = s[s.size() - suffix.size() + i];
    if (char(a >= 'A' && a <= 'Z' ? a + 32 : a) != suffix[i]) return false;
  }
  return true;
}

bool starts_with(std::string_view s, std::string_view p) { return s.substr(0, p.size()) == p; }

// Windows-1252 bytes 0x80–0x9F (0 = undefined); 0xA0–0xFF map to the same code point.
constexpr char16_t k_cp1252[32] = {0x20AC, 0,      0x201A, 0x0192, 0x201E, 0x2026, 0x2020, 0x2021,
                                   0x02C6, 0x2030, 0x0160, 0x2039, 0x0152, 0,      0x017D, 0,
                                   0,      0x2018, 0x2019, 0x201C, 0x201D, 0x2022, 0x2013, 0x2014,
                                   0x02DC, 0x2122, 0x0161, 0x203A, 0x0153, 0,      0x017E, 0x0178};

std::string quoted(std::string_view name) { return "'" + std::string(name) + "'"; }

}  // namespace

namespace detail {

/// Text clean-up shared by every format (see parse_document in document.hpp). `keep_indent` keeps
/// leading spaces (Markdown code and nested lists); PDF text loses them.
std::string normalize_text(std::string_view in, bool keep_indent) {
  // Pass 1: code-point level clean-up into `s`.
  std::string s;
  s.reserve(in.size());
  std::size_t i = 0;
  char32_t prev_cp = 0;          // last code point written (for composition)
  std::size_t prev_at = 0;       // where it starts in s
  while (i < in.size()) {
    const auto b = static_cast<unsigned char>(in[i]);
    char32_t cp;
    if (b < 0x80) {
      cp = b;
      ++i;
    } else if (!decode_utf8(in, i, cp)) {
      cp = 0xFFFD;
    }
    if (cp == '\r') {
      if (i < in.size() && in[i] == '\n') ++i;
      cp = '\n';
    }
    switch (cp) {
      case '\f': case 0x2028: case 0x2029: case 0x85: cp = '\n'; break;
      case '\t': case 0xA0: case 0x202F: case 0x205F: case 0x3000: cp = ' '; break;
      default: break;
    }
    if (cp >= 0x2000 && cp <= 0x200A) cp = ' ';
    if (cp == 0xAD || cp == 0x200B || cp == 0x200C || cp == 0x200D || cp == 0x2060 || cp == 0xFEFF) continue;
    if ((cp < 0x20 && cp != '\n') || cp == 0x7F || (cp >= 0x80 && cp < 0xA0)) continue;
    if (cp >= 0x300 && cp <= 0x36F && prev_cp != 0) {
      if (const char32_t c = compose(prev_cp, cp); c != 0) {
        s.resize(prev_at);
        append_utf8(s, c);
        prev_cp = c;
        continue;
      }
    }
    if (cp >= 0xFB00 && cp <= 0xFB06) {
      static constexpr const char* lig[] = {"ff", "fi", "fl", "ffi", "ffl", "st", "st"};
      s += lig[cp - 0xFB00];
      prev_cp = 0;
      continue;
    }
    prev_at = s.size();
    append_utf8(s, cp);
    prev_cp = cp;
  }

  // Pass 2: lines. Fold space runs, trim, join hyphenated line breaks, collapse blank-line runs.
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start <= s.size()) {
    std::size_t nl = s.find('\n', start);
    if (nl == std::string::npos) nl = s.size();
    std::string_view raw(s.data() + start, nl - start);
    std::string line;
    line.reserve(raw.size());
    std::size_t k = 0;
    while (k < raw.size() && raw[k] == ' ') ++k;
    if (keep_indent) line.append(k, ' ');
    bool space = false;
    for (; k < raw.size(); ++k) {
      if (raw[k] == ' ') { space = true; continue; }
      if (space) { line.push_back(' '); space = false; }
      line.push_back(raw[k]);
    }
    lines.push_back(std::move(line));
    start = nl + 1;
  }
  auto is_lower_start = [](const std::string& l) {
    std::size_t p = 0;
    char32_t cp = 0;
    if (l.empty() || !decode_utf8(l, p, cp)) return false;
    return detail::fold_case(cp) == cp && detail::is_word_char(cp) && !(cp >= '0' && cp <= '9');
  };
  std::string out;
  out.reserve(s.size());
  int blank_run = 0;
  for (std::size_t n = 0; n < lines.size(); ++n) {
    std::string& line = lines[n];
    // "permit-" + "tivity": a letter, a hyphen at the end of the line, a lower-case letter next.
    while (line.size() >= 2 && line.back() == '-' && n + 1 < lines.size()) {
      const char before = line[line.size() - 2];
      const bool letter_before = (static_cast<unsigned char>(before) >= 0x80) ||
                                 (before >= 'a' && before <= 'z') || (before >= 'A' && before <= 'Z');
      std::string& next = lines[n + 1];
      std::size_t lead = 0;
      while (lead < next.size() && next[lead] == ' ') ++lead;
      std::string next_trim = next.substr(lead);
      if (!letter_before || !is_lower_start(next_trim)) break;
      line.pop_back();
      line += next_trim;
      lines.erase(lines.begin() + std::ptrdiff_t(n) + 1);
    }
    if (line.find_first_not_of(' ') == std::string::npos) {
      if (!out.empty()) ++blank_run;
      continue;
    }
    if (!out.empty()) out += blank_run > 0 ? "\n\n" : "\n";
    blank_run = 0;
    out += line;
  }
  return out;
}

}  // namespace detail

namespace {

bool looks_like_markdown(std::string_view text) {
  std::size_t start = 0;
  std::string_view prev;
  while (start < text.size()) {
    std::size_t nl = text.find('\n', start);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = text.substr(start, nl - start);
    start = nl + 1;
    if (std::string heading; detail::atx_heading(line, heading) > 0 && !heading.empty()) return true;
    // a table separator row under a header row: | --- | :---: |
    if (line.find("---") != std::string_view::npos && line.find('|') != std::string_view::npos &&
        line.find_first_not_of("|-: ") == std::string_view::npos && prev.find('|') != std::string_view::npos)
      return true;
    prev = line;
  }
  return false;
}

std::string markdown_title(std::string_view text) {
  std::size_t start = 0;
  std::string_view prev;
  while (start < text.size()) {
    std::size_t nl = text.find('\n', start);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = text.substr(start, nl - start);
    start = nl + 1;
    if (std::string heading; detail::atx_heading(line, heading) > 0 && !heading.empty()) return heading;
    if (!prev.empty() && line.size() >= 3 && line.find_first_not_of('=') == std::string_view::npos)
      return std::string(prev);
    prev = line;
  }
  return {};
}

// Names a binary format from its magic bytes, or nullptr.
const char* binary_format(std::string_view s) {
  if (starts_with(s, "PK\x03\x04")) return "a ZIP container (DOCX, XLSX, ODT, EPUB, ...)";
  if (starts_with(s, "\xD0\xCF\x11\xE0")) return "an old Microsoft Office file (DOC, XLS, PPT)";
  if (starts_with(s, "\x89PNG")) return "a PNG image";
  if (starts_with(s, "\xFF\xD8\xFF")) return "a JPEG image";
  if (starts_with(s, "GIF8")) return "a GIF image";
  if (starts_with(s, "II*\0") || starts_with(s, std::string_view("MM\0*", 4))) return "a TIFF image";
  if (starts_with(s, "\x7F" "ELF")) return "an executable";
  if (starts_with(s, "\x1F\x8B")) return "a gzip archive";
  if (starts_with(s, "{\\rtf")) return "an RTF document";
  if (starts_with(s, "%!PS")) return "a PostScript file";
  if (starts_with(s, "\xFF\xFE") || starts_with(s, "\xFE\xFF")) return "UTF-16 text (save it as UTF-8)";
  std::string_view head = s.substr(0, 256);
  std::string lower;
  for (char c : head.substr(0, std::min<std::size_t>(head.size(), 64))) lower.push_back(char(c >= 'A' && c <= 'Z' ? c + 32 : c));
  const std::size_t first = lower.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && (starts_with(lower.substr(first), "<!doctype html") || starts_with(lower.substr(first), "<html")))
    return "an HTML page (save it as Markdown or PDF)";
  if (s.substr(0, 8192).find('\0') != std::string_view::npos) return "binary data";
  return nullptr;
}

std::once_flag g_poppler_quiet;
void quiet_poppler() {
  // poppler prints parse errors of damaged files to stderr; we report them as values instead.
  std::call_once(g_poppler_quiet, [] { poppler::set_debug_error_function([](const std::string&, void*) {}, nullptr); });
}

std::string utf8_of(const poppler::ustring& u) {
  const poppler::byte_array a = u.to_utf8();
  return std::string(a.begin(), a.end());
}

result<parsed_document> parse_pdf(std::string_view data, std::string_view name, parsed_document doc) {
  quiet_poppler();
  if (data.size() > std::size_t(std::numeric_limits<int>::max()))
    return fail(error_kind::invalid_document, quoted(name) + ": PDF larger than 2 GiB; split it");
  std::unique_ptr<poppler::document> pdf(poppler::document::load_from_raw_data(data.data(), int(data.size())));
  if (!pdf)
    return fail(error_kind::invalid_document,
                quoted(name) + ": not a readable PDF (" + std::to_string(data.size()) +
                    " bytes; truncated or damaged, poppler could not open it); re-export or re-download the file");
  if (pdf->is_locked())
    return fail(error_kind::invalid_document,
                quoted(name) + ": the PDF is password-protected; upload an unencrypted copy");
  const int n = pdf->pages();
  if (n <= 0)
    return fail(error_kind::invalid_document, quoted(name) + ": the PDF has no pages (truncated or damaged?)");
  doc.format = document_format::pdf;
  doc.page_count = n;
  std::vector<int> empty_pages;
  for (int p = 0; p < n; ++p) {
    std::unique_ptr<poppler::page> page(pdf->create_page(p));
    std::string text;
    if (page) text = detail::normalize_text(utf8_of(page->text(poppler::rectf(), poppler::page::physical_layout)), false);
    if (text.empty()) {
      empty_pages.push_back(p + 1);
      continue;
    }
    doc.pages.push_back(page_text{p + 1, std::move(text)});
  }
  if (doc.pages.empty())
    return fail(error_kind::no_text,
                quoted(name) + ": none of its " + std::to_string(n) +
                    (n == 1 ? " page has" : " pages have") +
                    " extractable text (a scanned or image-only PDF?); run OCR on it (e.g. ocrmypdf) and upload the result");
  if (!empty_pages.empty()) {
    std::string list;
    for (std::size_t k = 0; k < empty_pages.size() && k < 20; ++k) list += (k ? ", " : "") + std::to_string(empty_pages[k]);
    if (empty_pages.size() > 20) list += ", ...";
    doc.warnings.push_back(quoted(name) + ": page" + (empty_pages.size() > 1 ? "s " : " ") + list +
                           " of " + std::to_string(n) + " have no extractable text (images only?); they are not searchable");
  }
  std::string title = detail::normalize_text(utf8_of(pdf->get_title()), false);
  std::replace(title.begin(), title.end(), '\n', ' ');
  doc.title = title.empty() ? std::string(name) : title;
  return doc;
}

}  // namespace

result<parsed_document> parse_document(std::span<const std::byte> bytes, std::string_view name) {
  parsed_document doc;
  doc.name = std::string(name);
  doc.content_hash = detail::sha256_hex(bytes);
  const std::string_view data(reinterpret_cast<const char*>(bytes.data()), bytes.size());

  // PDF: the header may follow a little junk (the spec allows it within the first 1024 bytes).
  if (data.substr(0, 1024).find("%PDF-") != std::string_view::npos) return parse_pdf(data, name, std::move(doc));
  if (ends_with_ci(name, ".pdf"))
    return fail(error_kind::invalid_document,
                quoted(name) + ": named .pdf but has no %PDF- header in its first 1024 bytes (damaged, or not a PDF); re-export it");
  if (const char* what = binary_format(data))
    return fail(error_kind::unsupported_format,
                quoted(name) + ": not PDF, Markdown or plain text (looks like " + what +
                    "); convert it to PDF or Markdown and upload that");

  std::string_view text = data;
  if (starts_with(text, "\xEF\xBB\xBF")) text.remove_prefix(3);
  std::string repaired;
  if (const std::size_t bad = detail::first_invalid_utf8(text); bad != std::string_view::npos) {
    // Repair a few stray bytes as Windows-1252 (the usual culprit); many means it is not text.
    std::size_t invalid = 0, i = 0;
    char32_t cp;
    repaired.reserve(text.size() + text.size() / 8);
    while (i < text.size()) {
      const std::size_t at = i;
      if (decode_utf8(text, i, cp)) {
        repaired.append(text.substr(at, i - at));
        continue;
      }
      ++invalid;
      const auto b = static_cast<unsigned char>(text[at]);
      const char32_t mapped = b >= 0xA0 ? char32_t(b) : (b >= 0x80 ? char32_t(k_cp1252[b - 0x80]) : char32_t(0));
      if (mapped == 0) { invalid = text.size(); break; }
      append_utf8(repaired, mapped);
    }
    if (invalid > 16 && invalid * 100 > text.size())
      return fail(error_kind::invalid_document,
                  quoted(name) + ": not valid UTF-8 (first bad byte at offset " + std::to_string(bad) + ", " +
                      (invalid >= text.size() ? std::string("bytes undefined in Windows-1252 too")
                                              : std::to_string(invalid) + " bad bytes") +
                      "); re-save it as UTF-8");
    doc.warnings.push_back(quoted(name) + ": " + std::to_string(invalid) +
                           " byte(s) were not valid UTF-8 (first at offset " + std::to_string(bad) +
                           "); read them as Windows-1252");
    text = repaired;
  }

  const bool markdown = ends_with_ci(name, ".md") || ends_with_ci(name, ".markdown") ||
                        ends_with_ci(name, ".mdown") || ends_with_ci(name, ".mkd") || looks_like_markdown(text);
  doc.format = markdown ? document_format::markdown : document_format::text;
  std::string normalized = detail::normalize_text(text, markdown);
  if (normalized.find_first_not_of(" \n") == std::string::npos)
    return fail(error_kind::no_text, quoted(name) + ": contains no text (empty or whitespace only); nothing to index");
  if (markdown) doc.title = markdown_title(normalized);
  if (doc.title.empty()) doc.title = std::string(name);
  doc.pages.push_back(page_text{1, std::move(normalized)});
  return doc;
}

}  // namespace llmaterial::rag
