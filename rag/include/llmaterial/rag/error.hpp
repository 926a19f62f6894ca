#pragma once
/// Error values of llmaterial_rag (same shape as llmaterial_dsp's, but the two libraries never
/// include each other).
#include <string>
#include <utility>

#include <tl/expected.hpp>

namespace llmaterial::rag {

enum class error_kind {
  unsupported_format,  ///< not PDF, Markdown or plain text
  no_text,             ///< a document with no extractable text (scanned PDF, empty file)
  invalid_document,    ///< malformed file (truncated PDF, invalid UTF-8 beyond repair, ...)
  storage,             ///< SQLite failure (disk full, locked, corrupt)
  mismatch,            ///< embedding model/dimension differs from the store's
  not_found,           ///< no such document or chunk
  invalid_argument,
  backend,             ///< an embedding or LLM backend failed (unreachable, bad answer)
  internal
};

struct error {
  error_kind kind = error_kind::internal;
  std::string message;  ///< what, where (file, page, byte) and what to do
};

template <class T>
using result = tl::expected<T, error>;

inline tl::unexpected<error> fail(error_kind kind, std::string message) {
  return tl::unexpected<error>(error{kind, std::move(message)});
}

/// The kind's name as used in JSON error bodies ("no_text", "mismatch", ...).
const char* to_string(error_kind kind) noexcept;

}  // namespace llmaterial::rag
