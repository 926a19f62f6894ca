#pragma once
/// The one error type of the glue layer (pipeline, and everything above it: llm adapters, sim, daemon,
/// CLI). dsp::error and rag::error are converted at this edge; the CLI maps a kind to an exit code
/// (cli/exit_code) and the daemon to an HTTP status (daemon/http_status) — one table each.
#include <string>
#include <string_view>

#include <tl/expected.hpp>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/rag/error.hpp"

namespace llmaterial::pipeline {

/// What kind of failure. The names (to_string) are the `type` of the daemon's JSON error bodies.
enum class error_kind {
  invalid_argument,    ///< a caller-given value is out of range or malformed (options, geometry, JSON)
  invalid_config,      ///< the radar .cfg is malformed or inconsistent
  invalid_capture,     ///< capture bytes do not fit the configuration or layout
  invalid_document,    ///< an uploaded knowledge document cannot be read (unsupported, no text, corrupt)
  mismatch,            ///< two inputs that must agree do not (calibration fingerprint, embedding model)
  no_target,           ///< the capture holds nothing measurable
  not_found,           ///< no such document, calibration, identification, job
  io,                  ///< a file cannot be read or written
  storage,             ///< SQLite failed (disk full, locked, corrupt)
  backend,             ///< an LLM or embedding server failed and there was no fallback
  device,              ///< the radar or the capture card refused a command or stopped answering
  unavailable,         ///< the daemon is too busy (job queue full) or shutting down
  too_large,           ///< an input over a configured limit (request body, headers, upload)
  unauthorized,        ///< the daemon's token is missing or wrong
  method_not_allowed,  ///< an HTTP method a route does not take
  internal             ///< a bug: should never be seen
};

/// One failure: kind, a sentence a user can act on, and where (file, field, byte offset) when known.
struct error {
  error_kind kind = error_kind::internal;
  std::string message;  ///< what was wrong and what to do
  std::string where;    ///< "capture.bin", "geometry.radius_m", "radar.cfg:12"; may be empty
  /// "where: message" (or the message alone): the line the CLI prints and the HTTP body carries.
  std::string text() const { return where.empty() ? message : where + ": " + message; }
};

template <class T>
using result = tl::expected<T, error>;

/// Shorthand: `return fail(error_kind::io, "cannot read", path)`.
inline tl::unexpected<error> fail(error_kind kind, std::string message, std::string where = {}) {
  return tl::unexpected<error>(error{kind, std::move(message), std::move(where)});
}

/// "invalid_argument", "no_target", ... (stable: clients match on them).
std::string_view to_string(error_kind kind) noexcept;

/// Converts a library error at the edge; `where` names the input it came from.
error from_dsp(const dsp::error& e, std::string where = {});
error from_rag(const rag::error& e, std::string where = {});

}  // namespace llmaterial::pipeline
