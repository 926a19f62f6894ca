#include "llmaterial/rag/error.hpp"

namespace llmaterial::rag {

const char* to_string(error_kind kind) noexcept {
  switch (kind) {
    case error_kind::unsupported_format: return "unsupported_format";
    case error_kind::no_text: return "no_text";
    case error_kind::invalid_document: return "invalid_document";
    case error_kind::storage: return "storage";
    case error_kind::mismatch: return "mismatch";
    case error_kind::not_found: return "not_found";
    case error_kind::invalid_argument: return "invalid_argument";
    case error_kind::backend: return "backend";
    case error_kind::internal: return "internal";
  }
  return "internal";
}

}  // namespace llmaterial::rag
