#pragma once
/// multipart/form-data (RFC 7578, framing per RFC 2046 §5.1) for HTTP uploads: the boundary from
/// the request's Content-Type, an incremental parser that takes the body in pieces of any size,
/// and a one-shot helper. The body is scanned once (a KMP matcher over CRLF "--" boundary), so
/// feeding one byte at a time costs the same as feeding everything at once, and nothing is held
/// beyond the parts themselves and the header lines of the part being read (bounded by
/// multipart_limits). Bad input never throws: every function returns a multipart_error whose
/// message says what was wrong and in which part (1-based index and field name).
/// Accepted: an optional preamble before the first boundary line (which may also open the body
/// without a preceding CRLF), transport padding (spaces/tabs) after boundary lines, bare LF
/// instead of CRLF at the ends of the boundary and header lines, obsolete header folding, and a
/// body of zero parts ("--boundary--"). The CRLF before a delimiter inside the body must be a real
/// CRLF (the part data stays exact). Everything after the close delimiter is epilogue and ignored.
/// Rejected: a body without a close delimiter (truncated), a full delimiter followed by anything
/// but "--", padding or a line end, header lines that are not `Name: value` or hold control
/// characters, parts without `Content-Disposition: form-data; name="..."` (non-empty name), and
/// repeated Content-Disposition / Content-Type headers or repeated parameters.
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <tl/expected.hpp>

namespace llmaterial::daemon {

/// One field of a form.
struct multipart_part {
  std::string name;                     ///< form field name from Content-Disposition (never empty)
  std::optional<std::string> filename;  ///< present for file fields: filename*= (RFC 5987, decoded to UTF-8) wins over filename=
  std::string content_type;             ///< the part's Content-Type value as sent (trimmed), "text/plain" when absent (RFC 7578 §4.4)
  std::string data;                     ///< the part body, bytes exactly as sent (binary-safe)

  /// Field-wise equality (all four members).
  friend bool operator==(const multipart_part&, const multipart_part&) = default;
};

/// Bounds on what one body may make the parser hold; exceeding one is an error, never a truncation.
struct multipart_limits {
  std::size_t max_parts = 64;                          ///< parts per body
  std::size_t max_part_header_bytes = 16 * 1024;       ///< all header lines of one part, line ends and blank line included
  std::size_t max_total_bytes = std::size_t{256} << 20;  ///< whole body in bytes, preamble and epilogue included
};

/// Why a body (or Content-Type) was refused.
struct multipart_error {
  std::string message;   ///< "multipart: ..." naming what was wrong and the part/field where known
  std::size_t offset = 0;  ///< byte offset in the body where it went wrong (multipart_boundary: offset in the header value)
};

/// The boundary from a Content-Type header value, e.g. `multipart/form-data; boundary=XYZ`
/// (quoted or not; media type and parameter names case-insensitive; other parameters allowed).
/// Errors: another media type, no or repeated boundary parameter, malformed parameters, a boundary
/// that is empty, longer than 70 characters or has characters outside RFC 2046 bchars.
/// Pure function, thread-safe.
tl::expected<std::string, multipart_error> multipart_boundary(std::string_view content_type);

/// Incremental parser for one body. Feed the body's bytes in order, in pieces of any size (a split
/// may fall anywhere), then call finish() once at the end of the body. After an error every later
/// call returns the same error. Not thread-safe: one owner (e.g. one connection's strand); movable.
class multipart_parser {
 public:
  /// `boundary` as returned by multipart_boundary (without the leading "--"). An invalid boundary
  /// (empty, > 70 characters, not bchars) does not throw: the first feed()/finish() reports it.
  explicit multipart_parser(std::string boundary, multipart_limits limits = {});

  /// Consumes the next bytes of the body (copied as needed; `bytes` need not outlive the call).
  /// Errors: limits exceeded, malformed boundary or header lines, bad Content-Disposition.
  tl::expected<void, multipart_error> feed(std::string_view bytes);
  /// Ends the body and hands over the parts in body order (the parser is spent afterwards).
  /// Errors: no boundary line found, the body ended before the close delimiter, an earlier error,
  /// finish() called twice.
  tl::expected<std::vector<multipart_part>, multipart_error> finish();

  /// True once the close delimiter has been read (the rest of the body is epilogue); lets an HTTP
  /// reader know the form is complete. False after an error.
  bool complete() const noexcept;
  /// Bytes fed so far.
  std::size_t bytes_fed() const noexcept { return offset_; }

 private:
  enum class state { preamble, after_boundary, close_dash, padding, padding_cr, headers, body, epilogue, failed, finished };

  bool fail(std::string message, std::size_t offset);
  bool step_after_boundary(char c);
  bool end_of_headers();
  std::string describe_part(std::size_t index) const;

  std::string delimiter_;         // CRLF "--" boundary
  std::vector<std::size_t> fail_;  // KMP failure function of delimiter_
  multipart_limits limits_;
  state state_ = state::preamble;
  std::size_t matched_ = 0;       // bytes of delimiter_ matched so far (preamble, body)
  std::size_t offset_ = 0;        // bytes consumed
  std::size_t header_start_ = 0;  // body offset where the current part's header lines begin
  std::size_t line_start_ = 0;    // start of the current header line in header_buf_
  std::string header_buf_;
  std::vector<multipart_part> parts_;
  multipart_error error_;
};

/// Whole body at once: multipart_boundary(content_type), then feed(body) and finish().
/// Errors: those of multipart_boundary and multipart_parser. Thread-safe.
tl::expected<std::vector<multipart_part>, multipart_error> parse_multipart(std::string_view body,
                                                                           std::string_view content_type,
                                                                           const multipart_limits& limits = {});

/// First part named `name` (exact, case-sensitive), or nullptr. The pointer lives as long as `parts`.
const multipart_part* find_part(const std::vector<multipart_part>& parts, std::string_view name);

}  // namespace llmaterial::daemon
