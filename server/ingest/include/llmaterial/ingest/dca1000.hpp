#pragma once
/// The DCA1000EVM's two UDP protocols as bytes (formats.md §1, docs/live.md): config-port
/// commands and their 8-byte answers, and the 10-byte header of every data datagram. Pure
/// functions on memory: no socket here (dca1000_link.hpp sends them, dca1000_emulator.hpp
/// answers them). Little-endian throughout.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace llmaterial::ingest::dca1000 {

/// Config-port command codes (TI DCA1000EVM user guide; formats.md §1.4).
enum class command : std::uint16_t {
  reset_fpga = 0x01,
  reset_ar_device = 0x02,
  config_fpga_gen = 0x03,
  config_eeprom = 0x04,
  record_start = 0x05,
  record_stop = 0x06,
  system_connect = 0x09,
  system_error = 0x0A,  ///< sent by the FPGA on its own (status = bitmask), never by the host
  config_packet_data = 0x0B,
  read_fpga_version = 0x0E,
};

/// "RECORD_START", "SYSTEM_CONNECT", ... ("0x0C" for a code without a name).
std::string name(std::uint16_t code);

inline constexpr std::uint16_t header_magic = 0xA55A;  ///< bytes 5A A5
inline constexpr std::uint16_t footer_magic = 0xEEAA;  ///< bytes AA EE
inline constexpr std::size_t max_command_data = 504;
inline constexpr std::size_t response_bytes = 8;
inline constexpr std::size_t data_header_bytes = 10;  ///< seq u32 + byte_count u48
inline constexpr std::size_t max_payload_bytes = 1456;

/// `5A A5 | cmd | len | data | AA EE`. `data` longer than max_command_data is cut (callers pass
/// the fixed payloads below).
std::vector<std::byte> encode_command(command cmd, std::span<const std::uint8_t> data = {});

/// A request as the FPGA reads it (the emulator's side).
struct request {
  std::uint16_t code = 0;
  std::vector<std::uint8_t> data;
};
/// nullopt unless header, length and footer are all consistent.
std::optional<request> decode_command(std::span<const std::byte> datagram);

/// An 8-byte answer: the echoed code and a status (0 = success; READ_FPGA_VERSION: the version;
/// SYSTEM_ERROR: the bitmask).
struct response {
  std::uint16_t code = 0;
  std::uint16_t status = 0;
};
std::array<std::byte, response_bytes> encode_response(std::uint16_t code, std::uint16_t status);
/// nullopt for anything that is not exactly a well-formed 8-byte answer.
std::optional<response> decode_response(std::span<const std::byte> datagram);

/// CONFIG_FPGA_GEN's six bytes. Defaults: raw logging, 2 LVDS lanes (xWR68xx), LVDS capture,
/// Ethernet streaming, 16-bit samples, 30 s LVDS timeout.
struct fpga_config {
  std::uint8_t logging_mode = 1;   ///< 1 raw, 2 multi
  std::uint8_t lane_mode = 2;      ///< 1 = 4 lanes, 2 = 2 lanes
  std::uint8_t transfer_mode = 1;  ///< 1 LVDS capture, 2 playback
  std::uint8_t capture_mode = 2;   ///< 1 SD card, 2 Ethernet
  std::uint8_t data_format = 3;    ///< 1 = 12-bit, 2 = 14-bit, 3 = 16-bit
  std::uint8_t timer_s = 30;
};
std::array<std::uint8_t, 6> encode(const fpga_config& c);

/// CONFIG_PACKET_DATA: packet size (TI's DLL sends 1470), inter-packet delay in 8 ns FPGA ticks
/// (`ticks = delay_us · 1000 / 8`), reserved 0.
struct packet_config {
  std::uint16_t packet_size = 1470;
  double delay_us = 25;  ///< 5 … 500 µs; 25 µs ≈ 325 Mbit/s, 5 µs ≈ 706 Mbit/s
};
std::array<std::uint8_t, 6> encode(const packet_config& c);
/// The delay in microseconds a CONFIG_PACKET_DATA payload asks for (the emulator paces by it).
std::optional<double> decode_packet_delay_us(std::span<const std::uint8_t> data);

/// READ_FPGA_VERSION's status as "2.9" (+ " [Playback]" when bit 14 is set).
std::string fpga_version_text(std::uint16_t status);
/// SYSTEM_ERROR bits in words: "no LVDS data, LVDS buffer full" ("record completed" is bit 8).
std::string describe_system_error(std::uint16_t status);
inline constexpr std::uint16_t system_error_record_completed = 1u << 8;

/// The header of a data datagram: sequence number (1 for the first packet after RECORD_START)
/// and byte count (payload bytes sent before this packet = the stream offset of its payload).
struct data_header {
  std::uint32_t seq = 0;
  std::uint64_t byte_count = 0;  ///< 48 bits on the wire
};
/// nullopt for a datagram shorter than the header.
std::optional<data_header> decode_data_header(std::span<const std::byte> datagram) noexcept;
void encode_data_header(const data_header& h, std::span<std::byte, data_header_bytes> out) noexcept;

}  // namespace llmaterial::ingest::dca1000
