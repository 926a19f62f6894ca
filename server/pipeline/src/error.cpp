#include "llmaterial/pipeline/error.hpp"

namespace llmaterial::pipeline {

std::string_view to_string(error_kind kind) noexcept {
  switch (kind) {
    case error_kind::invalid_argument: return "invalid_argument";
    case error_kind::invalid_config: return "invalid_config";
    case error_kind::invalid_capture: return "invalid_capture";
    case error_kind::invalid_document: return "invalid_document";
    case error_kind::mismatch: return "mismatch";
    case error_kind::no_target: return "no_target";
    case error_kind::not_found: return "not_found";
    case error_kind::io: return "io";
    case error_kind::storage: return "storage";
    case error_kind::backend: return "backend";
    case error_kind::device: return "device";
    case error_kind::unavailable: return "unavailable";
    case error_kind::too_large: return "too_large";
    case error_kind::unauthorized: return "unauthorized";
    case error_kind::method_not_allowed: return "method_not_allowed";
    case error_kind::internal: return "internal";
  }
  return "internal";
}

error from_dsp(const dsp::error& e, std::string where) {
  error_kind k = error_kind::internal;
  switch (e.kind) {
    case dsp::error_kind::invalid_config: k = error_kind::invalid_config; break;
    case dsp::error_kind::invalid_capture: k = error_kind::invalid_capture; break;
    case dsp::error_kind::invalid_argument: k = error_kind::invalid_argument; break;
    case dsp::error_kind::mismatch: k = error_kind::mismatch; break;
    case dsp::error_kind::no_target: k = error_kind::no_target; break;
    case dsp::error_kind::internal: k = error_kind::internal; break;
  }
  return error{k, e.message, std::move(where)};
}

error from_rag(const rag::error& e, std::string where) {
  error_kind k = error_kind::internal;
  switch (e.kind) {
    case rag::error_kind::unsupported_format:
    case rag::error_kind::no_text:
    case rag::error_kind::invalid_document: k = error_kind::invalid_document; break;
    case rag::error_kind::storage: k = error_kind::storage; break;
    case rag::error_kind::mismatch: k = error_kind::mismatch; break;
    case rag::error_kind::not_found: k = error_kind::not_found; break;
    case rag::error_kind::invalid_argument: k = error_kind::invalid_argument; break;
    case rag::error_kind::backend: k = error_kind::backend; break;
    case rag::error_kind::internal: k = error_kind::internal; break;
  }
  return error{k, e.message, std::move(where)};
}

}  // namespace llmaterial::pipeline
