#pragma once
/// Turning an uploaded file into text with page provenance (PDF via poppler-cpp, Markdown,
/// plain text), and that text into structure-aware chunks.
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/rag/error.hpp"

namespace llmaterial::rag {

enum class document_format { pdf, markdown, text };
/// "pdf", "markdown" or "text" (as stored in documents.format).
const char* to_string(document_format f) noexcept;

struct page_text {
  int page = 1;  ///< 1-based; 1 for Markdown and text
  std::string text;
};

struct parsed_document {
  std::string name;            ///< file name as uploaded
  std::string title;           ///< first heading, PDF title or the file name
  document_format format = document_format::text;
  std::vector<page_text> pages;  ///< pages with text, in order (a PDF's text-less pages are left out)
  int page_count = 1;            ///< pages in the file, text-less ones included
  std::string content_hash;    ///< SHA-256 (hex) of the raw bytes: re-uploads are detected by it
  std::vector<std::string> warnings;  ///< non-fatal findings: PDF pages without text, bytes repaired as Windows-1252
};

/// Detects the format from the bytes (%PDF- magic; otherwise UTF-8 text, Markdown when the name
/// ends .md/.markdown or the text has Markdown headings) and extracts normalised text (Unicode
/// NFC-ish cleanup: CRLF → LF, ligatures and soft hyphens removed, hyphenated line breaks joined,
/// runs of spaces folded). Errors: unsupported_format (binary that is not a PDF: "x.docx: not
/// PDF, Markdown or plain text"), no_text (a PDF whose pages have no extractable text: "scanned?"),
/// invalid_document (a PDF poppler cannot open, invalid UTF-8).
result<parsed_document> parse_document(std::span<const std::byte> bytes, std::string_view name);

/// Where a chunk's text moves on to another page: from byte `offset` of the text on, it is on `page`.
struct page_mark {
  std::uint32_t offset = 0;
  int page = 1;
};

/// One chunk with its provenance.
struct chunk {
  int ordinal = 0;           ///< position in the document
  int page_start = 1;
  int page_end = 1;
  std::string heading_path;  ///< "Glass > Soda-lime glass" (Markdown/PDF headings above it)
  std::string text;
  /// The page changes inside `text`, offsets ascending; empty when it is all on page_start. A
  /// citation names the page of the sentence it quotes (page_at), not the chunk's first page.
  std::vector<page_mark> page_marks;
};

/// The page of the byte at `offset` of a chunk's text that starts on `page_start`.
int page_at(int page_start, std::span<const page_mark> marks, std::size_t offset) noexcept;

struct chunk_options {
  std::size_t target_chars = 900;   ///< aim for chunks about this long
  std::size_t max_chars = 1800;     ///< never longer, heading-path prefix and overlap included
  std::size_t overlap_chars = 150;  ///< carried from the end of the previous chunk (whole sentences, same section only)
};

/// Splits by structure: headings start chunks (Markdown ATX/setext; in PDFs, single-line numbered
/// titles like "2.3 Soda-lime glass"), paragraphs, Markdown tables, lists and code fences are kept
/// whole while they fit; a larger block is cut between sentences (paragraphs), rows (tables, header
/// row repeated), items (lists) or lines (code), and a single sentence or row longer than a chunk at
/// a space (only a word longer than a whole chunk is ever cut). Consecutive chunks of one section
/// overlap by the last whole sentences of the previous chunk (≤ overlap_chars, never across a
/// heading). Each chunk's text begins with its heading path so retrieval sees the context; a
/// heading without body and without sub-headings becomes a chunk of its own. Chunk pages come
/// from the pages their blocks were on. Deterministic; an empty document gives no chunks.
std::vector<chunk> chunk_document(const parsed_document& doc, const chunk_options& options = {});

}  // namespace llmaterial::rag
