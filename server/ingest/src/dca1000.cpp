#include "llmaterial/ingest/dca1000.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace llmaterial::ingest::dca1000 {

namespace {

std::uint16_t le16(std::span<const std::byte> b, std::size_t at) {
  return static_cast<std::uint16_t>(std::to_integer<unsigned>(b[at]) | (std::to_integer<unsigned>(b[at + 1]) << 8));
}

void put16(std::vector<std::byte>& out, std::uint16_t v) {
  out.push_back(static_cast<std::byte>(v & 0xFF));
  out.push_back(static_cast<std::byte>(v >> 8));
}

}  // namespace

std::string name(std::uint16_t code) {
  switch (code) {
    case 0x01: return "RESET_FPGA";
    case 0x02: return "RESET_AR_DEV";
    case 0x03: return "CONFIG_FPGA_GEN";
    case 0x04: return "CONFIG_EEPROM";
    case 0x05: return "RECORD_START";
    case 0x06: return "RECORD_STOP";
    case 0x07: return "PLAYBACK_START";
    case 0x08: return "PLAYBACK_STOP";
    case 0x09: return "SYSTEM_CONNECT";
    case 0x0A: return "SYSTEM_ERROR";
    case 0x0B: return "CONFIG_PACKET_DATA";
    case 0x0E: return "READ_FPGA_VERSION";
    default: break;
  }
  char buf[8];
  std::snprintf(buf, sizeof buf, "0x%02X", code);
  return buf;
}

std::vector<std::byte> encode_command(command cmd, std::span<const std::uint8_t> data) {
  const std::size_t n = std::min(data.size(), max_command_data);
  std::vector<std::byte> out;
  out.reserve(8 + n);
  put16(out, header_magic);
  put16(out, static_cast<std::uint16_t>(cmd));
  put16(out, static_cast<std::uint16_t>(n));
  for (std::size_t i = 0; i < n; ++i) out.push_back(static_cast<std::byte>(data[i]));
  put16(out, footer_magic);
  return out;
}

std::optional<request> decode_command(std::span<const std::byte> d) {
  if (d.size() < 8 || le16(d, 0) != header_magic) return std::nullopt;
  const std::size_t n = le16(d, 4);
  if (n > max_command_data || d.size() != 8 + n || le16(d, 6 + n) != footer_magic) return std::nullopt;
  request r;
  r.code = le16(d, 2);
  r.data.reserve(n);
  for (std::size_t i = 0; i < n; ++i) r.data.push_back(std::to_integer<std::uint8_t>(d[6 + i]));
  return r;
}

std::array<std::byte, response_bytes> encode_response(std::uint16_t code, std::uint16_t status) {
  std::vector<std::byte> v;
  put16(v, header_magic);
  put16(v, code);
  put16(v, status);
  put16(v, footer_magic);
  std::array<std::byte, response_bytes> out{};
  std::copy(v.begin(), v.end(), out.begin());
  return out;
}

std::optional<response> decode_response(std::span<const std::byte> d) {
  if (d.size() != response_bytes || le16(d, 0) != header_magic || le16(d, 6) != footer_magic) return std::nullopt;
  return response{le16(d, 2), le16(d, 4)};
}

std::array<std::uint8_t, 6> encode(const fpga_config& c) {
  return {c.logging_mode, c.lane_mode, c.transfer_mode, c.capture_mode, c.data_format, c.timer_s};
}

std::array<std::uint8_t, 6> encode(const packet_config& c) {
  const double us = std::clamp(std::isfinite(c.delay_us) ? c.delay_us : 25.0, 5.0, 500.0);
  const auto ticks = static_cast<std::uint16_t>(std::lround(us * 1000.0 / 8.0));
  return {static_cast<std::uint8_t>(c.packet_size & 0xFF), static_cast<std::uint8_t>(c.packet_size >> 8),
          static_cast<std::uint8_t>(ticks & 0xFF), static_cast<std::uint8_t>(ticks >> 8), 0, 0};
}

std::optional<double> decode_packet_delay_us(std::span<const std::uint8_t> data) {
  if (data.size() < 4) return std::nullopt;
  const unsigned ticks = data[2] | (static_cast<unsigned>(data[3]) << 8);
  return ticks * 8.0 / 1000.0;
}

std::string fpga_version_text(std::uint16_t status) {
  std::string s = std::to_string(status & 0x7F) + "." + std::to_string((status >> 7) & 0x7F);
  if (status & (1u << 14)) s += " [Playback]";
  return s;
}

std::string describe_system_error(std::uint16_t status) {
  static constexpr const char* bits[] = {"no LVDS data",       "no header (multi mode)", "EEPROM failure",
                                         "SD card detected",   "SD card removed",        "SD card full",
                                         "mode configuration failure", "DDR full",       "record completed",
                                         "LVDS buffer full",   "playback completed",     "playback out of sequence"};
  std::string out;
  for (unsigned i = 0; i < 16; ++i) {
    if (!(status & (1u << i))) continue;
    if (!out.empty()) out += ", ";
    out += i < std::size(bits) ? bits[i] : "bit " + std::to_string(i);
  }
  return out.empty() ? "no error bits" : out;
}

std::optional<data_header> decode_data_header(std::span<const std::byte> d) noexcept {
  if (d.size() < data_header_bytes) return std::nullopt;
  data_header h;
  for (int i = 3; i >= 0; --i) h.seq = (h.seq << 8) | std::to_integer<std::uint32_t>(d[static_cast<std::size_t>(i)]);
  for (int i = 9; i >= 4; --i) h.byte_count = (h.byte_count << 8) | std::to_integer<std::uint64_t>(d[static_cast<std::size_t>(i)]);
  return h;
}

void encode_data_header(const data_header& h, std::span<std::byte, data_header_bytes> out) noexcept {
  for (int i = 0; i < 4; ++i) out[static_cast<std::size_t>(i)] = static_cast<std::byte>((h.seq >> (8 * i)) & 0xFF);
  for (int i = 0; i < 6; ++i) out[static_cast<std::size_t>(4 + i)] = static_cast<std::byte>((h.byte_count >> (8 * i)) & 0xFF);
}

}  // namespace llmaterial::ingest::dca1000
