// multipart/form-data parsing: framing, splits anywhere, headers, limits and error messages.
#include <gtest/gtest.h>

#include <cstddef>
#include <ostream>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/daemon/multipart.hpp"

namespace llmaterial::daemon {
// Readable failure output (gtest finds it by ADL).
void PrintTo(const multipart_part& p, std::ostream* os) {
  *os << "{name='" << p.name << "', filename=" << (p.filename ? "'" + *p.filename + "'" : std::string("none"))
      << ", content_type='" << p.content_type << "', data=" << p.data.size() << " bytes}";
}
}  // namespace llmaterial::daemon

using namespace llmaterial::daemon;
using namespace std::string_literals;

namespace {

constexpr std::string_view boundary = "----LLMaterialFormBoundary7MA4YWxkTrZu0gW";
const std::string content_type = "multipart/form-data; boundary=" + std::string(boundary);

std::string dash_boundary() { return "--" + std::string(boundary); }

// ~2 KB of deterministic binary with NULs, CRs and delimiter lookalikes (CRLF "--" and
// a boundary prefix that breaks off one byte before the end).
std::string capture_bytes() {
  std::string out;
  std::uint32_t x = 0x12345678u;
  for (int i = 0; i < 2000; ++i) {
    x = x * 1664525u + 1013904223u;
    out += static_cast<char>(x >> 24);
  }
  out.insert(100, "\0\0\0"s);
  out.insert(300, "\r\n--");
  out.insert(500, "\r\n--" + std::string(boundary.substr(0, boundary.size() - 1)) + "X");
  out.insert(900, "\r\r\n--" + std::string(boundary.substr(0, 10)));
  out.insert(1200, dash_boundary());  // no CRLF before it: data
  out += "\r\n-";                     // ends in a delimiter prefix
  return out;
}

const std::string config_text = "profileCfg 0 77 7 5.6 60 0 0 29.982 1 256 10000 0 0 30\r\nframeCfg 0 0 128 1 100 1 0\n";
const std::string options_json = R"({"background_subtracted": true, "geometry": {"shape": "cylinder", "radius_m": 0.04}})";

std::string realistic_body() {
  const std::string b = dash_boundary();
  return b + "\r\n"
             "Content-Disposition: form-data; name=\"capture\"; filename=\"glass_cup.bin\"\r\n"
             "Content-Type: application/octet-stream\r\n"
             "\r\n" +
         capture_bytes() + "\r\n" + b +
         "\r\n"
         "Content-Disposition: form-data; name=\"config\"; filename=\"profile.cfg\"\r\n"
         "Content-Type: text/plain\r\n"
         "\r\n" +
         config_text + "\r\n" + b +
         "\r\n"
         "Content-Disposition: form-data; name=\"options\"\r\n"
         "Content-Type: application/json\r\n"
         "\r\n" +
         options_json + "\r\n" + b + "--\r\n";
}

std::vector<multipart_part> realistic_parts() {
  return {{"capture", "glass_cup.bin", "application/octet-stream", capture_bytes()},
          {"config", "profile.cfg", "text/plain", config_text},
          {"options", std::nullopt, "application/json", options_json}};
}

// Feeds `pieces` in order, then finishes.
tl::expected<std::vector<multipart_part>, multipart_error> parse_pieces(const std::vector<std::string_view>& pieces,
                                                                        const multipart_limits& limits = {}) {
  multipart_parser parser{std::string(boundary), limits};
  for (std::string_view piece : pieces)
    if (auto fed = parser.feed(piece); !fed) return tl::unexpected(fed.error());
  return parser.finish();
}

std::vector<multipart_part> parse_ok(std::string_view body, const std::string& type = content_type) {
  auto parts = parse_multipart(body, type);
  EXPECT_TRUE(parts.has_value()) << parts.error().message << " at byte " << parts.error().offset;
  return parts ? *parts : std::vector<multipart_part>{};
}

multipart_error parse_error(std::string_view body, const multipart_limits& limits = {},
                            const std::string& type = content_type) {
  auto parts = parse_multipart(body, type, limits);
  EXPECT_FALSE(parts.has_value()) << "parsed " << (parts ? parts->size() : 0) << " parts";
  return parts ? multipart_error{} : parts.error();
}

std::string field(std::string_view name, std::string_view value) {
  return dash_boundary() + "\r\nContent-Disposition: form-data; name=\"" + std::string(name) + "\"\r\n\r\n" +
         std::string(value) + "\r\n";
}
std::string close() { return dash_boundary() + "--\r\n"; }

}  // namespace

TEST(Multipart, SimpleTwoFields) {
  const auto parts = parse_ok(field("material", "glass") + field("note", "cup, 8 cm") + close());
  const std::vector<multipart_part> expected{{"material", std::nullopt, "text/plain", "glass"},
                                             {"note", std::nullopt, "text/plain", "cup, 8 cm"}};
  EXPECT_EQ(parts, expected);
}

TEST(Multipart, FileFieldHasFilenameAndContentType) {
  const std::string body = dash_boundary() +
                           "\r\nContent-Disposition: form-data; name=\"capture\"; filename=\"adc_data.bin\"\r\n"
                           "Content-Type: application/octet-stream\r\n\r\nABC\r\n" +
                           dash_boundary() +
                           "\r\nContent-Disposition: form-data; name=\"empty\"; filename=\"\"\r\n"
                           "Content-Type: application/octet-stream\r\n\r\n\r\n" +
                           close();
  const auto parts = parse_ok(body);
  const std::vector<multipart_part> expected{{"capture", "adc_data.bin", "application/octet-stream", "ABC"},
                                             {"empty", "", "application/octet-stream", ""}};
  EXPECT_EQ(parts, expected);
}

TEST(Multipart, BinaryDataWithNulsAndDelimiterLookalikesIsExact) {
  const std::string data = "\0\x01\r\n--\r\n--"s + std::string(boundary.substr(0, 20)) + "\r\r\n-\n--" +
                           std::string(boundary) + "\r\n-" + std::string(boundary) + "\0\r"s;
  const auto parts = parse_ok(dash_boundary() +
                              "\r\nContent-Disposition: form-data; name=\"blob\"; filename=\"b.bin\"\r\n\r\n" + data +
                              "\r\n" + close());
  ASSERT_EQ(parts.size(), 1u);
  EXPECT_EQ(parts[0].data, data);
  EXPECT_EQ(parts[0].data.size(), data.size());
}

TEST(Multipart, RealisticBodyParsesToThreeParts) {
  EXPECT_EQ(parse_ok(realistic_body()), realistic_parts());
}

TEST(Multipart, SplitAtEveryByteGivesSameParts) {
  const std::string body = realistic_body();
  const std::string_view all(body);
  const auto one_shot = parse_ok(body);
  ASSERT_EQ(one_shot, realistic_parts());
  for (std::size_t cut = 0; cut <= body.size(); ++cut) {
    const auto parts = parse_pieces({all.substr(0, cut), all.substr(cut)});
    ASSERT_TRUE(parts.has_value()) << "cut at " << cut << ": " << parts.error().message;
    ASSERT_EQ(*parts, one_shot) << "cut at " << cut;
  }
}

TEST(Multipart, OneBytePiecesGiveSameParts) {
  const std::string body = realistic_body();
  std::vector<std::string_view> pieces;
  for (std::size_t i = 0; i < body.size(); ++i) pieces.push_back(std::string_view(body).substr(i, 1));
  const auto parts = parse_pieces(pieces);
  ASSERT_TRUE(parts.has_value()) << parts.error().message;
  EXPECT_EQ(*parts, realistic_parts());
}

TEST(Multipart, RandomPiecesGiveSameParts) {
  const std::string body = realistic_body();
  const std::string_view all(body);
  std::mt19937 rng(20240611);
  for (int round = 0; round < 200; ++round) {
    std::uniform_int_distribution<std::size_t> size(0, round % 2 == 0 ? 8 : 300);  // empty pieces too
    std::vector<std::string_view> pieces;
    for (std::size_t at = 0; at < body.size();) {
      const std::size_t n = std::min(size(rng), body.size() - at);
      pieces.push_back(all.substr(at, n));
      at += n;
    }
    const auto parts = parse_pieces(pieces);
    ASSERT_TRUE(parts.has_value()) << "round " << round << ": " << parts.error().message;
    ASSERT_EQ(*parts, realistic_parts()) << "round " << round;
  }
}

TEST(Multipart, PreambleAndEpilogueAreIgnored) {
  const std::string body = "This is the preamble.\r\n--" + std::string(boundary.substr(0, 8)) + "\r\n\r\n" +
                           field("a", "1") + dash_boundary() + "--  \r\nThis is the epilogue.\r\n" +
                           field("ignored", "x") + close();
  const std::vector<multipart_part> expected{{"a", std::nullopt, "text/plain", "1"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, CrlfMayOpenTheBodyBeforeTheFirstBoundary) {
  const std::vector<multipart_part> expected{{"a", std::nullopt, "text/plain", "1"}};
  EXPECT_EQ(parse_ok("\r\n" + field("a", "1") + close()), expected);
}

TEST(Multipart, CloseDelimiterWithoutFinalCrlfAndZeroParts) {
  const std::vector<multipart_part> one{{"a", std::nullopt, "text/plain", "1"}};
  EXPECT_EQ(parse_ok(field("a", "1") + dash_boundary() + "--"), one);
  EXPECT_EQ(parse_ok(dash_boundary() + "--\r\n"), std::vector<multipart_part>{});
}

TEST(Multipart, TransportPaddingAfterBoundaryIsTolerated) {
  const std::string body = dash_boundary() + " \t \r\nContent-Disposition: form-data; name=\"a\"\r\n\r\n1\r\n" +
                           dash_boundary() + "\t\r\nContent-Disposition: form-data; name=\"b\"\r\n\r\n2\r\n" + close();
  const std::vector<multipart_part> expected{{"a", std::nullopt, "text/plain", "1"},
                                             {"b", std::nullopt, "text/plain", "2"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, BareLfHeaderLinesAreTolerated) {
  const std::string body = dash_boundary() +
                           "\nContent-Disposition: form-data; name=\"a\"; filename=\"a.txt\"\n"
                           "Content-Type: text/csv\n\nx,y\r\n" +
                           close();
  const std::vector<multipart_part> expected{{"a", "a.txt", "text/csv", "x,y"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, HeaderNamesAndParametersAreCaseInsensitive) {
  const std::string body = dash_boundary() +
                           "\r\ncontent-disposition: Form-Data; NAME=\"a\"; FileName=\"f.txt\"\r\n"
                           "CONTENT-TYPE:text/markdown; charset=utf-8\r\n"
                           "X-Other: ignored\r\n\r\n# hi\r\n" +
                           close();
  const std::vector<multipart_part> expected{{"a", "f.txt", "text/markdown; charset=utf-8", "# hi"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, QuotedStringEscapesAndUnquotedValues) {
  const std::string body = dash_boundary() +
                           "\r\nContent-Disposition: form-data; name=\"say \\\"hi\\\"\"; filename=\"a\\\\b; c.txt\"\r\n\r\n1\r\n" +
                           dash_boundary() + "\r\nContent-Disposition: form-data ; name = plain ;\r\n\r\n2\r\n" +
                           dash_boundary() +
                           "\r\nContent-Disposition: form-data; name=\"win\"; filename=\"C:\\dir\\f.txt\"\r\n\r\n3\r\n" +
                           close();
  const std::vector<multipart_part> expected{{"say \"hi\"", "a\\b; c.txt", "text/plain", "1"},
                                             {"plain", std::nullopt, "text/plain", "2"},
                                             {"win", "C:\\dir\\f.txt", "text/plain", "3"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, FoldedHeaderLineContinuesThePreviousOne) {
  const std::string body = dash_boundary() + "\r\nContent-Disposition: form-data;\r\n name=\"a\"\r\n\r\n1\r\n" + close();
  const std::vector<multipart_part> expected{{"a", std::nullopt, "text/plain", "1"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, FilenameStarIsDecoded) {
  const std::string body =
      dash_boundary() +
      "\r\nContent-Disposition: form-data; name=\"doc\"; filename=\"EUR rates.txt\"; "
      "filename*=UTF-8''%e2%82%ac%20rates.txt\r\n\r\n1\r\n" +
      dash_boundary() + "\r\nContent-Disposition: form-data; name=\"latin\"; filename*=iso-8859-1'de'Gr%FC%DFe.txt\r\n\r\n2\r\n" +
      dash_boundary() + "\r\nContent-Disposition: form-data; name=\"q\"; filename*=\"utf-8''a%2Fb\"\r\n\r\n3\r\n" +
      close();
  const std::vector<multipart_part> expected{{"doc", "\xE2\x82\xAC rates.txt", "text/plain", "1"},
                                             {"latin", "Gr\xC3\xBC\xC3\x9F" "e.txt", "text/plain", "2"},
                                             {"q", "a/b", "text/plain", "3"}};
  EXPECT_EQ(parse_ok(body), expected);
}

TEST(Multipart, BadFilenameStarIsAnErrorNamingTheField) {
  for (const char* bad : {"UTF-8''%e2%82", "UTF-8''%zz", "UTF-8''50%", "KOI8-R''abc", "noquotes", "UTF-8''a%00b"}) {
    const auto e = parse_error(dash_boundary() + "\r\nContent-Disposition: form-data; name=\"doc\"; filename*=" + bad +
                               "\r\n\r\n1\r\n" + close());
    EXPECT_NE(e.message.find("part 1 (field 'doc') filename*"), std::string::npos) << bad << ": " << e.message;
  }
}

TEST(Multipart, MissingContentTypeDefaultsToTextPlain) {
  const auto parts = parse_ok(field("a", "1") + close());
  ASSERT_EQ(parts.size(), 1u);
  EXPECT_EQ(parts[0].content_type, "text/plain");
  EXPECT_FALSE(parts[0].filename.has_value());
}

TEST(Multipart, FindPartReturnsFirstByNameOrNull) {
  const auto parts = parse_ok(field("a", "1") + field("b", "2") + field("a", "3") + close());
  ASSERT_NE(find_part(parts, "a"), nullptr);
  EXPECT_EQ(find_part(parts, "a")->data, "1");
  EXPECT_EQ(find_part(parts, "a"), &parts[0]);
  EXPECT_EQ(find_part(parts, "b"), &parts[1]);
  EXPECT_EQ(find_part(parts, "A"), nullptr);
  EXPECT_EQ(find_part(parts, "c"), nullptr);
}

TEST(Multipart, BoundaryFromContentType) {
  EXPECT_EQ(multipart_boundary("multipart/form-data; boundary=abc123").value(), "abc123");
  EXPECT_EQ(multipart_boundary("multipart/form-data; boundary=\"a b:c?\"").value(), "a b:c?");
  EXPECT_EQ(multipart_boundary("Multipart/Form-Data;BOUNDARY=XyZ").value(), "XyZ");
  EXPECT_EQ(multipart_boundary("multipart/form-data; charset=utf-8; Boundary=\"--x--\"; foo=bar").value(), "--x--");
  const std::string seventy(70, 'b');
  EXPECT_EQ(multipart_boundary("multipart/form-data; boundary=" + seventy).value(), seventy);
}

TEST(Multipart, QuotedBoundaryParsesTheBody) {
  const auto parts = parse_ok(field("a", "1") + close(), "multipart/form-data; BOUNDARY=\"" + std::string(boundary) + "\"");
  const std::vector<multipart_part> expected{{"a", std::nullopt, "text/plain", "1"}};
  EXPECT_EQ(parts, expected);
}

TEST(Multipart, BadContentTypeIsAnError) {
  const auto message = [](std::string_view ct) {
    auto b = multipart_boundary(ct);
    EXPECT_FALSE(b.has_value()) << ct;
    return b ? std::string() : b.error().message;
  };
  EXPECT_EQ(message("multipart/form-data"), "multipart: Content-Type has no boundary parameter");
  EXPECT_EQ(message("multipart/form-data; charset=utf-8"), "multipart: Content-Type has no boundary parameter");
  EXPECT_EQ(message("multipart/mixed; boundary=abc"), "multipart: Content-Type is 'multipart/mixed', expected multipart/form-data");
  EXPECT_EQ(message("application/json"), "multipart: Content-Type is 'application/json', expected multipart/form-data");
  EXPECT_EQ(message(""), "multipart: Content-Type has no media type, expected multipart/form-data");
  EXPECT_EQ(message("multipart/form-data; boundary=" + std::string(71, 'b')),
            "multipart: the boundary is 71 characters long, RFC 2046 allows at most 70");
  EXPECT_EQ(message("multipart/form-data; boundary=\"\""), "multipart: the boundary is empty");
  EXPECT_EQ(message("multipart/form-data; boundary=\"abc "), "multipart: Content-Type parameter 'boundary' has an unterminated quoted string");
  EXPECT_EQ(message("multipart/form-data; boundary=a; boundary=b"), "multipart: Content-Type has parameter 'boundary' twice");
  EXPECT_EQ(message("multipart/form-data; boundary=a\rb"), "multipart: the boundary has byte 0x0D at position 1, which RFC 2046 does not allow");
  EXPECT_EQ(message("multipart/form-data; boundary=\"ab \""), "multipart: the boundary ends with a space, which RFC 2046 does not allow");
  EXPECT_EQ(message("multipart/form-data; boundary"), "multipart: Content-Type parameter 'boundary' has no '=value'");
  // A bad Content-Type reaches parse_multipart's caller unchanged.
  EXPECT_EQ(parse_error(field("a", "1") + close(), {}, "text/plain").message,
            "multipart: Content-Type is 'text/plain', expected multipart/form-data");
}

TEST(Multipart, ParserWithInvalidBoundaryReportsItOnFeedAndFinish) {
  multipart_parser parser(std::string(71, 'x'));
  auto fed = parser.feed("--xx");
  ASSERT_FALSE(fed.has_value());
  EXPECT_EQ(fed.error().message, "multipart: the boundary is 71 characters long, RFC 2046 allows at most 70");
  auto done = parser.finish();
  ASSERT_FALSE(done.has_value());
  EXPECT_EQ(done.error().message, fed.error().message);
}

TEST(Multipart, EveryTruncationIsAnError) {
  const std::string body = realistic_body();
  const std::size_t complete_at = body.size() - 2;  // "--boundary--" read; only the final CRLF missing
  for (std::size_t len = 0; len < body.size(); ++len) {
    const auto parts = parse_multipart(std::string_view(body).substr(0, len), content_type);
    if (len < complete_at) {
      ASSERT_FALSE(parts.has_value()) << "prefix of " << len << " bytes parsed to " << parts->size() << " parts";
      EXPECT_EQ(parts.error().offset, len) << parts.error().message;
    } else {
      ASSERT_TRUE(parts.has_value()) << len << ": " << parts.error().message;
      EXPECT_EQ(*parts, realistic_parts());
    }
  }
}

TEST(Multipart, TruncationMessagesNameThePartAndField) {
  const std::string body = realistic_body();
  const auto message = [&](std::size_t len) {
    auto parts = parse_multipart(std::string_view(body).substr(0, len), content_type);
    return parts ? std::string("parsed") : parts.error().message;
  };
  const std::size_t config_data = body.find(config_text);
  const std::size_t options_headers = body.find("Content-Disposition: form-data; name=\"options\"");
  const std::size_t capture_data = body.find(capture_bytes());
  EXPECT_EQ(message(config_data + 10), "multipart: body ended inside part 2 (field 'config') before the closing boundary");
  EXPECT_EQ(message(capture_data + 500), "multipart: body ended inside part 1 (field 'capture') before the closing boundary");
  EXPECT_EQ(message(options_headers + 5), "multipart: body ended inside the headers of part 3 before the closing boundary");
  EXPECT_EQ(message(options_headers - 1),
            "multipart: body ended in the boundary line after part 2 (field 'config') before the closing boundary");
  EXPECT_EQ(message(body.size() - 3),
            "multipart: body ended in the boundary line after part 3 (field 'options') before the closing boundary");
  EXPECT_EQ(message(body.size() - 4),
            "multipart: body ended in the boundary line after part 3 (field 'options') before the closing boundary");
  EXPECT_EQ(message(body.size() - 5),
            "multipart: body ended inside part 3 (field 'options') before the closing boundary");
  EXPECT_EQ(message(0), "multipart: no boundary line found (the body is empty)");
  EXPECT_EQ(message(5), "multipart: no boundary line found");
}

TEST(Multipart, GarbageBodyHasNoBoundaryLine) {
  const auto e = parse_error("hello world, this is not a form\r\n-- nope\r\n");
  EXPECT_EQ(e.message, "multipart: no boundary line found");
  EXPECT_EQ(e.offset, 42u);
  // A boundary that does not start a line is preamble: here the close delimiter is the first
  // boundary line, so (as RFC 2046 says) the form is empty.
  EXPECT_EQ(parse_ok("x" + field("a", "1") + close()), std::vector<multipart_part>{});
  EXPECT_EQ(parse_error("x" + dash_boundary() + "--").message, "multipart: no boundary line found");
}

TEST(Multipart, GarbageAfterBoundaryIsAnError) {
  auto e = parse_error(dash_boundary() + "xyz\r\n" + field("a", "1") + close());
  EXPECT_EQ(e.message, "multipart: the first boundary line has byte 0x78 after the boundary where a line end was expected");
  EXPECT_EQ(e.offset, dash_boundary().size());
  e = parse_error(field("a", "1") + dash_boundary() + "-x");
  EXPECT_EQ(e.message,
            "multipart: the boundary line after part 1 (field 'a') has a single '-' after the boundary (a close "
            "delimiter ends in \"--\")");
  e = parse_error(field("a", "1") + dash_boundary() + " \rx");
  EXPECT_EQ(e.message, "multipart: the boundary line after part 1 (field 'a') has a CR not followed by LF");
}

TEST(Multipart, PartWithoutNameIsAnError) {
  const auto e = parse_error(field("a", "1") + field("b", "2") + dash_boundary() +
                             "\r\nContent-Disposition: form-data; filename=\"x.bin\"\r\n\r\n3\r\n" + close());
  EXPECT_EQ(e.message, "multipart: part 3 has no Content-Disposition name");
  EXPECT_EQ(e.offset, 2 * field("a", "1").size() + dash_boundary().size() + 2);
  EXPECT_EQ(parse_error(dash_boundary() + "\r\nContent-Disposition: form-data; name=\"\"\r\n\r\n1\r\n" + close()).message,
            "multipart: part 1 has no Content-Disposition name");
}

TEST(Multipart, BadPartHeadersAreErrors) {
  const auto message = [](const std::string& headers) {
    return parse_error(field("first", "1") + dash_boundary() + "\r\n" + headers + "\r\n1\r\n" + close()).message;
  };
  EXPECT_EQ(message(""), "multipart: part 2 has no Content-Disposition header");
  EXPECT_EQ(message("Content-Type: text/plain\r\n"), "multipart: part 2 has no Content-Disposition header");
  EXPECT_EQ(message("Content-Disposition: attachment; name=\"a\"\r\n"),
            "multipart: part 2 Content-Disposition is 'attachment', expected form-data");
  EXPECT_EQ(message("Content-Disposition form-data; name=\"a\"\r\n"), "multipart: part 2 header line 1 is not 'Name: value'");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\"\r\nbad header: x\r\n"),
            "multipart: part 2 header line 2 is not 'Name: value'");
  EXPECT_EQ(message(" Content-Disposition: form-data; name=\"a\"\r\n"), "multipart: part 2 header line 1 starts with whitespace");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\0\"\r\n"s),
            "multipart: part 2 header line 1 has control byte 0x00");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\"\rX: y\r\n"),
            "multipart: part 2 header line 1 has control byte 0x0D");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\r\n"),
            "multipart: part 2 Content-Disposition parameter 'name' has an unterminated quoted string");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\"; name=\"b\"\r\n"),
            "multipart: part 2 Content-Disposition has parameter 'name' twice");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\"\r\nContent-Disposition: form-data; name=\"b\"\r\n"),
            "multipart: part 2 has two Content-Disposition headers");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\"\r\nContent-Type: a/b\r\ncontent-type: c/d\r\n"),
            "multipart: part 2 has two Content-Type headers");
  EXPECT_EQ(message("Content-Disposition: form-data; name=\"a\" x\r\n"),
            "multipart: part 2 Content-Disposition parameter 'name' has text after its quoted value");
}

TEST(Multipart, TooManyPartsIsAnError) {
  multipart_limits limits;
  limits.max_parts = 3;
  std::string body;
  for (int i = 0; i < 3; ++i) body += field("f" + std::to_string(i), "v");
  EXPECT_EQ(parse_multipart(body + close(), content_type, limits).value().size(), 3u);
  const auto e = parse_error(body + field("f3", "v") + close(), limits);
  EXPECT_EQ(e.message, "multipart: more than 3 parts");
  EXPECT_EQ(e.offset, body.size() + dash_boundary().size() + 1);
  std::string many;
  for (int i = 0; i < 65; ++i) many += field("f" + std::to_string(i), "v");
  EXPECT_EQ(parse_error(many + close()).message, "multipart: more than 64 parts");
}

TEST(Multipart, HeadersTooBigIsAnError) {
  const std::string start = dash_boundary() + "\r\n";
  const std::string cd = "Content-Disposition: form-data; name=\"a\"\r\n";
  // Exactly at the limit: header lines plus the blank line.
  multipart_limits limits;
  limits.max_part_header_bytes = cd.size() + 2;
  EXPECT_TRUE(parse_multipart(start + cd + "\r\n1\r\n" + close(), content_type, limits).has_value());
  limits.max_part_header_bytes = cd.size() + 1;
  auto e = parse_error(start + cd + "\r\n1\r\n" + close(), limits);
  EXPECT_EQ(e.message, "multipart: part 1 headers exceed " + std::to_string(cd.size() + 1) + " bytes");
  EXPECT_EQ(e.offset, start.size() + cd.size() + 1);
  // The default limit, with one endless header line (no line end ever comes).
  e = parse_error(field("a", "1") + start + "X-Long: " + std::string(20000, 'x'));
  EXPECT_EQ(e.message, "multipart: part 2 headers exceed 16384 bytes");
}

TEST(Multipart, TotalTooBigIsAnError) {
  const std::string body = field("a", std::string(1000, 'z')) + close();
  multipart_limits limits;
  limits.max_total_bytes = body.size();
  EXPECT_TRUE(parse_multipart(body, content_type, limits).has_value());
  limits.max_total_bytes = body.size() - 1;
  const auto e = parse_error(body, limits);
  EXPECT_EQ(e.message, "multipart: body exceeds " + std::to_string(body.size() - 1) + " bytes");
  EXPECT_EQ(e.offset, body.size() - 1);
  // Counted across feeds, epilogue included.
  limits.max_total_bytes = 100;
  multipart_parser parser{std::string(boundary), limits};
  ASSERT_TRUE(parser.feed(std::string(60, 'p')).has_value());
  auto fed = parser.feed(std::string(41, 'p'));
  ASSERT_FALSE(fed.has_value());
  EXPECT_EQ(fed.error().message, "multipart: body exceeds 100 bytes");
}

TEST(Multipart, ErrorsAreStickyAndFinishIsOnce) {
  multipart_parser parser{std::string(boundary)};
  ASSERT_FALSE(parser.feed(dash_boundary() + "!").has_value());
  const auto again = parser.feed(field("a", "1") + close());
  ASSERT_FALSE(again.has_value());
  EXPECT_EQ(again.error().message.find("multipart: the first boundary line has byte 0x21"), 0u);
  EXPECT_FALSE(parser.finish().has_value());

  multipart_parser ok{std::string(boundary)};
  ASSERT_TRUE(ok.feed(field("a", "1")).has_value());
  EXPECT_FALSE(ok.complete());
  ASSERT_TRUE(ok.feed(close() + "epilogue").has_value());
  EXPECT_TRUE(ok.complete());
  EXPECT_EQ(ok.bytes_fed(), field("a", "1").size() + close().size() + 8);
  ASSERT_TRUE(ok.finish().has_value());
  const auto twice = ok.finish();
  ASSERT_FALSE(twice.has_value());
  EXPECT_EQ(twice.error().message, "multipart: finish() called twice");
}

TEST(Multipart, OneMiBPartFedOneByteAtATimeFinishes) {
  // Dense with CRs and delimiter prefixes, so the matcher keeps backing off.
  const std::string unit = "\r\n--" + std::string(boundary.substr(0, 30)) + "\r\r\n-ab\0"s;
  std::string data;
  while (data.size() < (std::size_t{1} << 20)) data += unit;
  const std::string body = dash_boundary() +
                           "\r\nContent-Disposition: form-data; name=\"capture\"; filename=\"big.bin\"\r\n\r\n" + data +
                           "\r\n" + close();
  multipart_parser parser{std::string(boundary)};
  for (char c : body) ASSERT_TRUE(parser.feed(std::string_view(&c, 1)).has_value());
  const auto parts = parser.finish();
  ASSERT_TRUE(parts.has_value()) << parts.error().message;
  ASSERT_EQ(parts->size(), 1u);
  EXPECT_EQ((*parts)[0].data.size(), data.size());
  EXPECT_TRUE((*parts)[0].data == data);
}
