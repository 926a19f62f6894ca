#pragma once
/// Error values of llmaterial_dsp: expected failures (bad capture, bad cfg, inconsistent input)
/// travel as `result<T>`; exceptions never leave this library.
#include <string>
#include <utility>

#include <tl/expected.hpp>

namespace llmaterial::dsp {

/// What kind of failure; the server maps these to HTTP statuses and the CLI to exit codes.
enum class error_kind {
  invalid_config,   ///< a .cfg that is malformed or inconsistent
  invalid_capture,  ///< capture bytes that do not fit the configuration or layout
  invalid_argument, ///< a caller-given value out of range (NaN geometry, negative diameter, ...)
  mismatch,         ///< two inputs that must agree do not (calibration fingerprint, background dims)
  no_target,        ///< processing found nothing to measure
  internal          ///< a bug: should never be seen
};

/// One failure: what went wrong and where (file:line, byte offset, field), said so a user can act.
struct error {
  error_kind kind = error_kind::internal;
  std::string message;
};

template <class T>
using result = tl::expected<T, error>;

/// Shorthand for returning a failure: `return fail(error_kind::invalid_config, "...")`.
inline tl::unexpected<error> fail(error_kind kind, std::string message) {
  return tl::unexpected<error>(error{kind, std::move(message)});
}

/// Short name of an error kind ("invalid_config", ...), for JSON error bodies and logs.
const char* to_string(error_kind kind) noexcept;

}  // namespace llmaterial::dsp
