// multipart/form-data parsing (multipart.hpp).
//
// The body is one pass of a state machine. In the preamble and inside part data, a KMP matcher
// runs over the delimiter CRLF "--" boundary; the matcher starts the preamble as if a CRLF had
// come just before the body, so a body that opens with "--boundary" needs no special case. Inside
// part data the bytes the matcher is holding are always a prefix of the delimiter, so no
// lookbehind buffer is needed: when a match breaks, the bytes that fell out of it are known
// (delimiter prefix + the current byte) and are appended to the part. Each byte is looked at a
// bounded number of times (amortised), whatever the sizes of the pieces fed, which keeps
// 1-byte feeds linear. Runs without a CR are copied in bulk.
// Header lines of a part are collected (bounded by max_part_header_bytes) and parsed at the blank
// line, so a split inside a header line needs no care either.
#include "llmaterial/daemon/multipart.hpp"

#include <algorithm>
#include <cstdint>
#include <new>
#include <utility>

namespace llmaterial::daemon {
namespace {

constexpr std::size_t max_boundary_chars = 70;  // RFC 2046 §5.1.1

char ascii_lower(char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; }

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return ascii_lower(x) == ascii_lower(y);
         });
}

bool is_ows(char c) { return c == ' ' || c == '\t'; }

std::string_view trim_ows(std::string_view s) {
  while (!s.empty() && is_ows(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_ows(s.back())) s.remove_suffix(1);
  return s;
}

bool is_alnum(char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }

// RFC 7230 tchar: header field names and parameter names.
bool is_tchar(char c) { return is_alnum(c) || std::string_view("!#$%&'*+-.^_`|~").find(c) != std::string_view::npos; }

// RFC 2046 bchars.
bool is_bchar(char c) { return is_alnum(c) || std::string_view("'()+_,-./:=? ").find(c) != std::string_view::npos; }

bool is_control(unsigned char c) { return (c < 0x20 && c != '\t') || c == 0x7f; }

std::string hex_byte(unsigned char c) {
  constexpr char digits[] = "0123456789ABCDEF";
  return std::string("0x") + digits[c >> 4] + digits[c & 0xf];
}

std::optional<std::string> boundary_problem(std::string_view b) {
  if (b.empty()) return "multipart: the boundary is empty";
  if (b.size() > max_boundary_chars)
    return "multipart: the boundary is " + std::to_string(b.size()) + " characters long, RFC 2046 allows at most 70";
  for (std::size_t i = 0; i < b.size(); ++i)
    if (!is_bchar(b[i]))
      return "multipart: the boundary has byte " + hex_byte(static_cast<unsigned char>(b[i])) + " at position " +
             std::to_string(i) + ", which RFC 2046 does not allow";
  if (b.back() == ' ') return "multipart: the boundary ends with a space, which RFC 2046 does not allow";
  return std::nullopt;
}

struct parameter {
  std::string_view name;
  std::string value;
  std::size_t offset = 0;  // where the parameter starts in the header value
};

struct parsed_value {
  std::string_view type;
  std::vector<parameter> params;
};

struct value_error {
  std::string message;
  std::size_t offset = 0;
};

// `type *( ";" name "=" ( token / quoted-string ) )` as in Content-Type and Content-Disposition.
// Unquoted values run to the next ';' (trimmed), which also admits RFC 5987 ext-values. In quoted
// strings only \" and \\ are escapes; any other backslash is kept, because some clients send
// Windows paths (C:\dir\f.txt) in filename="..." without escaping them.
tl::expected<parsed_value, value_error> parse_header_value(std::string_view v) {
  parsed_value out;
  std::size_t i = std::min(v.find(';'), v.size());
  out.type = trim_ows(v.substr(0, i));
  const auto skip_ows = [&] {
    while (i < v.size() && is_ows(v[i])) ++i;
  };
  while (i < v.size()) {
    ++i;  // the ';'
    skip_ows();
    if (i == v.size()) break;  // a trailing ';'
    if (v[i] == ';') continue;
    const std::size_t start = i;
    while (i < v.size() && is_tchar(v[i]) && v[i] != '=') ++i;
    if (i == start) return tl::unexpected(value_error{"has a malformed parameter", start});
    parameter p;
    p.name = v.substr(start, i - start);
    p.offset = start;
    skip_ows();
    if (i == v.size() || v[i] != '=')
      return tl::unexpected(value_error{"parameter '" + std::string(p.name) + "' has no '=value'", start});
    ++i;
    skip_ows();
    if (i < v.size() && v[i] == '"') {
      ++i;
      bool closed = false;
      while (i < v.size()) {
        const char c = v[i];
        if (c == '\\' && i + 1 < v.size() && (v[i + 1] == '"' || v[i + 1] == '\\')) {
          p.value += v[i + 1];
          i += 2;
        } else if (c == '"') {
          ++i;
          closed = true;
          break;
        } else {
          p.value += c;
          ++i;
        }
      }
      if (!closed)
        return tl::unexpected(value_error{"parameter '" + std::string(p.name) + "' has an unterminated quoted string", start});
      skip_ows();
      if (i < v.size() && v[i] != ';')
        return tl::unexpected(
            value_error{"parameter '" + std::string(p.name) + "' has text after its quoted value", i});
    } else {
      const std::size_t end = std::min(v.find(';', i), v.size());
      p.value = std::string(trim_ows(v.substr(i, end - i)));
      i = end;
      if (p.value.empty()) return tl::unexpected(value_error{"parameter '" + std::string(p.name) + "' is empty", start});
    }
    for (const parameter& q : out.params)
      if (iequals(q.name, p.name))
        return tl::unexpected(value_error{"has parameter '" + std::string(p.name) + "' twice", start});
    out.params.push_back(std::move(p));
  }
  return out;
}

const parameter* find_param(const parsed_value& v, std::string_view name) {
  for (const parameter& p : v.params)
    if (iequals(p.name, name)) return &p;
  return nullptr;
}

bool valid_utf8(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    std::size_t len = 0;
    std::uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xe0) == 0xc0) {
      len = 2;
      cp = c & 0x1f;
    } else if ((c & 0xf0) == 0xe0) {
      len = 3;
      cp = c & 0x0f;
    } else if ((c & 0xf8) == 0xf0) {
      len = 4;
      cp = c & 0x07;
    } else {
      return false;
    }
    if (s.size() - i < len) return false;
    for (std::size_t k = 1; k < len; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3f);
    }
    constexpr std::uint32_t min_for_len[] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < min_for_len[len] || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return false;
    i += len;
  }
  return true;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// RFC 5987 ext-value: charset "'" [language] "'" pct-encoded bytes; UTF-8 or ISO-8859-1 → UTF-8.
tl::expected<std::string, std::string> decode_ext_value(std::string_view ext) {
  const std::size_t q1 = ext.find('\'');
  const std::size_t q2 = q1 == std::string_view::npos ? q1 : ext.find('\'', q1 + 1);
  if (q2 == std::string_view::npos) return tl::unexpected(std::string("is not of the form charset'language'value"));
  const std::string_view charset = ext.substr(0, q1);
  const std::string_view encoded = ext.substr(q2 + 1);
  std::string raw;
  raw.reserve(encoded.size());
  for (std::size_t i = 0; i < encoded.size(); ++i) {
    if (encoded[i] != '%') {
      raw += encoded[i];
      continue;
    }
    if (encoded.size() - i < 3 || hex_value(encoded[i + 1]) < 0 || hex_value(encoded[i + 2]) < 0)
      return tl::unexpected("has a bad percent escape at position " + std::to_string(q2 + 1 + i));
    raw += static_cast<char>(hex_value(encoded[i + 1]) * 16 + hex_value(encoded[i + 2]));
    i += 2;
  }
  std::string out;
  if (iequals(charset, "UTF-8")) {
    if (!valid_utf8(raw)) return tl::unexpected(std::string("is not valid UTF-8"));
    out = std::move(raw);
  } else if (iequals(charset, "ISO-8859-1")) {
    for (const char ch : raw) {
      const auto c = static_cast<unsigned char>(ch);
      if (c < 0x80) {
        out += ch;
      } else {
        out += static_cast<char>(0xc0 | (c >> 6));
        out += static_cast<char>(0x80 | (c & 0x3f));
      }
    }
  } else {
    return tl::unexpected("has charset '" + std::string(charset) + "'; only UTF-8 and ISO-8859-1 are supported");
  }
  for (const char ch : out)
    if (is_control(static_cast<unsigned char>(ch)) || ch == '\t')
      return tl::unexpected(std::string("decodes to a control character"));
  return out;
}

// Field names go into messages: keep them short and printable.
std::string quoted_field(std::string_view name) {
  constexpr std::size_t max_chars = 60;
  std::string out = "'";
  for (std::size_t i = 0; i < name.size() && i < max_chars; ++i)
    out += is_control(static_cast<unsigned char>(name[i])) ? '?' : name[i];
  if (name.size() > max_chars) out += "...";
  return out + "'";
}

}  // namespace

tl::expected<std::string, multipart_error> multipart_boundary(std::string_view content_type) {
  try {
    auto parsed = parse_header_value(content_type);
    if (!parsed) return tl::unexpected(multipart_error{"multipart: Content-Type " + parsed.error().message, parsed.error().offset});
    if (!iequals(parsed->type, "multipart/form-data"))
      return tl::unexpected(multipart_error{
          parsed->type.empty() ? std::string("multipart: Content-Type has no media type, expected multipart/form-data")
                               : "multipart: Content-Type is '" + std::string(parsed->type) +
                                     "', expected multipart/form-data",
          0});
    const parameter* b = find_param(*parsed, "boundary");
    if (b == nullptr) return tl::unexpected(multipart_error{"multipart: Content-Type has no boundary parameter", 0});
    if (auto problem = boundary_problem(b->value)) return tl::unexpected(multipart_error{std::move(*problem), b->offset});
    return b->value;
  } catch (const std::bad_alloc&) {
    return tl::unexpected(multipart_error{"multipart: out of memory", 0});
  }
}

multipart_parser::multipart_parser(std::string boundary, multipart_limits limits) : limits_(limits) {
  if (auto problem = boundary_problem(boundary)) {
    state_ = state::failed;
    error_ = {std::move(*problem), 0};
    return;
  }
  delimiter_ = "\r\n--" + boundary;
  const std::size_t m = delimiter_.size();
  fail_.assign(m + 1, 0);
  std::size_t k = 0;
  for (std::size_t j = 1; j < m; ++j) {
    while (k > 0 && delimiter_[j] != delimiter_[k]) k = fail_[k];
    if (delimiter_[j] == delimiter_[k]) ++k;
    fail_[j + 1] = k;
  }
  matched_ = 2;  // as if the body were preceded by CRLF: the first delimiter may open it
}

bool multipart_parser::complete() const noexcept { return state_ == state::epilogue; }

bool multipart_parser::fail(std::string message, std::size_t offset) {
  state_ = state::failed;
  error_ = {std::move(message), offset};
  parts_.clear();
  header_buf_.clear();
  return false;
}

std::string multipart_parser::describe_part(std::size_t index) const {
  std::string out = "part " + std::to_string(index + 1);
  if (index < parts_.size()) out += " (field " + quoted_field(parts_[index].name) + ")";
  return out;
}

// One byte of a boundary line after "--boundary": "--" closes, else padding and a line end.
bool multipart_parser::step_after_boundary(char c) {
  const auto where = [&] {
    return parts_.empty() ? std::string("the first boundary line") : "the boundary line after " + describe_part(parts_.size() - 1);
  };
  switch (state_) {
    case state::after_boundary:
      if (c == '-') {
        state_ = state::close_dash;
        return true;
      }
      break;
    case state::close_dash:
      if (c == '-') {
        state_ = state::epilogue;
        return true;
      }
      return fail("multipart: " + where() + " has a single '-' after the boundary (a close delimiter ends in \"--\")",
                  offset_);
    case state::padding_cr:
      if (c == '\n') break;
      return fail("multipart: " + where() + " has a CR not followed by LF", offset_);
    default:
      break;
  }
  if (state_ != state::padding_cr) {
    if (is_ows(c)) {
      state_ = state::padding;
      return true;
    }
    if (c == '\r') {
      state_ = state::padding_cr;
      return true;
    }
    if (c != '\n')
      return fail("multipart: " + where() + " has byte " + hex_byte(static_cast<unsigned char>(c)) +
                      " after the boundary where a line end was expected",
                  offset_);
  }
  // The line end: a new part's headers begin.
  if (parts_.size() >= limits_.max_parts)
    return fail("multipart: more than " + std::to_string(limits_.max_parts) + " parts", offset_);
  state_ = state::headers;
  header_buf_.clear();
  line_start_ = 0;
  header_start_ = offset_ + 1;
  return true;
}

// The blank line after a part's headers: parse them and start the part.
bool multipart_parser::end_of_headers() {
  const std::size_t index = parts_.size();
  const std::string part = "part " + std::to_string(index + 1);
  struct header {
    std::string_view name;
    std::string value;
  };
  std::vector<header> headers;
  const std::string_view all(header_buf_.data(), line_start_);  // without the blank line
  std::size_t pos = 0;
  std::size_t line_no = 0;
  while (pos < all.size()) {
    const std::size_t nl = all.find('\n', pos);  // every collected line ends in LF
    std::string_view line = all.substr(pos, nl - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    ++line_no;
    const std::size_t line_offset = header_start_ + pos;
    const std::string line_name = part + " header line " + std::to_string(line_no);
    for (std::size_t k = 0; k < line.size(); ++k)
      if (is_control(static_cast<unsigned char>(line[k])))
        return fail("multipart: " + line_name + " has control byte " + hex_byte(static_cast<unsigned char>(line[k])),
                    line_offset + k);
    if (line.empty()) return fail("multipart: " + line_name + " is empty", line_offset);
    if (is_ows(line.front())) {  // obsolete folding: continues the previous header
      if (headers.empty()) return fail("multipart: " + line_name + " starts with whitespace", line_offset);
      headers.back().value += ' ';
      headers.back().value += trim_ows(line);
    } else {
      const std::size_t colon = line.find(':');
      const bool named = colon != std::string_view::npos && colon > 0 &&
                         std::all_of(line.begin(), line.begin() + static_cast<std::ptrdiff_t>(colon), is_tchar);
      if (!named) return fail("multipart: " + line_name + " is not 'Name: value'", line_offset);
      headers.push_back({line.substr(0, colon), std::string(trim_ows(line.substr(colon + 1)))});
    }
    pos = nl + 1;
  }

  const header* disposition = nullptr;
  const header* type = nullptr;
  for (const header& h : headers) {
    const bool is_cd = iequals(h.name, "Content-Disposition");
    const bool is_ct = iequals(h.name, "Content-Type");
    if ((is_cd && disposition != nullptr) || (is_ct && type != nullptr))
      return fail("multipart: " + part + " has two " + std::string(is_cd ? "Content-Disposition" : "Content-Type") +
                      " headers",
                  header_start_);
    if (is_cd) disposition = &h;
    if (is_ct) type = &h;
  }
  if (disposition == nullptr) return fail("multipart: " + part + " has no Content-Disposition header", header_start_);
  auto cd = parse_header_value(disposition->value);
  if (!cd) return fail("multipart: " + part + " Content-Disposition " + cd.error().message, header_start_);
  if (!iequals(cd->type, "form-data"))
    return fail("multipart: " + part + " Content-Disposition is '" + std::string(cd->type) + "', expected form-data",
                header_start_);
  const parameter* name = find_param(*cd, "name");
  if (name == nullptr || name->value.empty())
    return fail("multipart: " + part + " has no Content-Disposition name", header_start_);

  multipart_part p;
  p.name = name->value;
  if (const parameter* ext = find_param(*cd, "filename*")) {
    auto decoded = decode_ext_value(ext->value);
    if (!decoded)
      return fail("multipart: " + part + " (field " + quoted_field(p.name) + ") filename* " + decoded.error(),
                  header_start_);
    p.filename = std::move(*decoded);
  } else if (const parameter* plain = find_param(*cd, "filename")) {
    p.filename = plain->value;
  }
  p.content_type = (type == nullptr || type->value.empty()) ? std::string("text/plain") : type->value;
  parts_.push_back(std::move(p));
  header_buf_.clear();
  state_ = state::body;
  matched_ = 0;
  return true;
}

tl::expected<void, multipart_error> multipart_parser::feed(std::string_view bytes) {
  try {
    if (state_ == state::failed) return tl::unexpected(error_);
    if (state_ == state::finished) {
      fail("multipart: feed() after finish()", offset_);
      return tl::unexpected(error_);
    }
    if (bytes.size() > limits_.max_total_bytes - offset_) {
      fail("multipart: body exceeds " + std::to_string(limits_.max_total_bytes) + " bytes", limits_.max_total_bytes);
      return tl::unexpected(error_);
    }
    const std::size_t m = delimiter_.size();
    std::size_t i = 0;
    while (i < bytes.size()) {
      switch (state_) {
        case state::epilogue:
          offset_ += bytes.size() - i;
          return {};
        case state::preamble:
        case state::body: {
          const bool in_body = state_ == state::body;
          if (matched_ == 0) {  // bulk: nothing can start a delimiter before the next CR
            const std::size_t cr = std::min(bytes.find('\r', i), bytes.size());
            if (in_body) parts_.back().data.append(bytes.data() + i, cr - i);
            offset_ += cr - i;
            i = cr;
            if (i == bytes.size()) break;
          }
          const char c = bytes[i];
          const std::size_t held = matched_;
          std::size_t next = held;
          while (next > 0 && delimiter_[next] != c) next = fail_[next];
          if (delimiter_[next] == c) ++next;
          if (in_body) {
            // The bytes that left the match: the front of (held delimiter prefix + c).
            const std::size_t released = held + 1 - next;
            std::string& data = parts_.back().data;
            if (released <= held) {
              data.append(delimiter_, 0, released);
            } else {
              data.append(delimiter_, 0, held);
              data += c;
            }
          }
          matched_ = next;
          ++offset_;
          ++i;
          if (matched_ == m) {
            matched_ = 0;
            state_ = state::after_boundary;
          }
          break;
        }
        case state::after_boundary:
        case state::close_dash:
        case state::padding:
        case state::padding_cr:
          if (!step_after_boundary(bytes[i])) return tl::unexpected(error_);
          ++offset_;
          ++i;
          break;
        case state::headers: {
          const char c = bytes[i];
          if (header_buf_.size() >= limits_.max_part_header_bytes) {
            fail("multipart: part " + std::to_string(parts_.size() + 1) + " headers exceed " +
                     std::to_string(limits_.max_part_header_bytes) + " bytes",
                 offset_);
            return tl::unexpected(error_);
          }
          header_buf_ += c;
          ++offset_;
          ++i;
          if (c == '\n') {
            const std::size_t len = header_buf_.size() - 1 - line_start_;
            const bool blank = len == 0 || (len == 1 && header_buf_[line_start_] == '\r');
            if (blank) {
              if (!end_of_headers()) return tl::unexpected(error_);
              // Size the part's buffer once: its end is the next delimiter when this feed holds it
              // (a whole body handed in at once), else what this feed still holds. Growing a
              // multi-megabyte string by doubling costs a copy and fresh page faults per step.
              const std::string_view rest = bytes.substr(i);
              const std::size_t end = rest.find(delimiter_);
              parts_.back().data.reserve(end == std::string_view::npos ? rest.size() : end);
            } else {
              line_start_ = header_buf_.size();
            }
          }
          break;
        }
        case state::failed:
        case state::finished:
          return tl::unexpected(error_);
      }
    }
    return {};
  } catch (const std::bad_alloc&) {
    fail("multipart: out of memory", offset_);
    return tl::unexpected(error_);
  }
}

tl::expected<std::vector<multipart_part>, multipart_error> multipart_parser::finish() {
  try {
    switch (state_) {
      case state::failed:
        return tl::unexpected(error_);
      case state::finished:
        fail("multipart: finish() called twice", offset_);
        return tl::unexpected(error_);
      case state::epilogue: {
        state_ = state::finished;
        return std::move(parts_);
      }
      case state::preamble:
        fail(offset_ == 0 ? "multipart: no boundary line found (the body is empty)" : "multipart: no boundary line found",
             offset_);
        break;
      case state::after_boundary:
      case state::close_dash:
      case state::padding:
      case state::padding_cr:
        fail("multipart: body ended in " +
                 (parts_.empty() ? std::string("the first boundary line")
                                 : "the boundary line after " + describe_part(parts_.size() - 1)) +
                 " before the closing boundary",
             offset_);
        break;
      case state::headers:
        fail("multipart: body ended inside the headers of part " + std::to_string(parts_.size() + 1) +
                 " before the closing boundary",
             offset_);
        break;
      case state::body:
        fail("multipart: body ended inside " + describe_part(parts_.size() - 1) + " before the closing boundary",
             offset_);
        break;
    }
    return tl::unexpected(error_);
  } catch (const std::bad_alloc&) {
    fail("multipart: out of memory", offset_);
    return tl::unexpected(error_);
  }
}

tl::expected<std::vector<multipart_part>, multipart_error> parse_multipart(std::string_view body,
                                                                           std::string_view content_type,
                                                                           const multipart_limits& limits) {
  auto boundary = multipart_boundary(content_type);
  if (!boundary) return tl::unexpected(std::move(boundary.error()));
  try {
    multipart_parser parser(std::move(*boundary), limits);
    if (auto fed = parser.feed(body); !fed) return tl::unexpected(std::move(fed.error()));
    return parser.finish();
  } catch (const std::bad_alloc&) {
    return tl::unexpected(multipart_error{"multipart: out of memory", 0});
  }
}

const multipart_part* find_part(const std::vector<multipart_part>& parts, std::string_view name) {
  for (const multipart_part& p : parts)
    if (p.name == name) return &p;
  return nullptr;
}

}  // namespace llmaterial::daemon
