#pragma once
/// DCA1000 capture decoding and encoding (formats.md §2). Works on bytes in memory; reading
/// files (and joining _Raw_0.bin, _Raw_1.bin, ...) is the caller's job. Every function here is
/// stateless and safe to call from several threads at once.
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/radar_cube.hpp"

namespace llmaterial::dsp {

/// raw: LVDS lane groups as the DCA1000 streams them (UDP payload, Studio adc_data.bin,
/// DCA1000EVM_CLI with reorderEnable=0); delaned: DCA1000EVM_CLI with reorderEnable=1.
enum class lane_layout { raw, delaned };
enum class iq_order { i_first, q_first };

/// Everything needed to map bytes to samples, beyond the radar config.
struct capture_layout {
  lane_layout lanes = lane_layout::raw;
  iq_order iq = iq_order::i_first;
  int num_lanes = 2;         ///< 2 (xWR16xx/18xx/68xx, and xWR14xx on 2 lanes) or 4 (xWR12xx/14xx)
  bool interleaved = false;  ///< channel-interleaved samples (xWR14xx); false = per-RX blocks

  bool operator==(const capture_layout&) const = default;
};

/// The layout a config implies: I/Q order from adcbufCfg SampleSwap, interleave from
/// ChanInterleave, raw lanes, 2 lanes.
capture_layout default_layout(const radar_config& cfg);
/// "raw/i-first/2-lane/blocks" style description.
std::string to_string(const capture_layout& layout);

/// Checks that `cfg` can be decoded in `layout` (complex samples, no HSI header, 2 or 4 lanes,
/// 3 RX only interleaved, N a multiple of the lane count for raw per-RX blocks) without touching
/// any bytes. Errors: invalid_capture naming the cfg line to change; invalid_argument for a lane
/// count other than 2 or 4.
result<void> validate_layout(const radar_config& cfg, const capture_layout& layout);

/// What the decoder found besides the samples.
struct decode_report {
  capture_layout layout;
  std::size_t bytes_in = 0;         ///< stream bytes offered (after removing packet framing)
  std::size_t frames = 0;           ///< complete frames decoded
  std::size_t dropped_bytes = 0;    ///< trailing bytes not forming a complete frame
  std::size_t dropped_chirps = 0;   ///< complete chirps in the dropped partial frame
  bool truncated_chirp = false;     ///< the stream ends inside a chirp
  std::size_t clipped_samples = 0;  ///< components at the int16 rails (-32768 or 32767)
  std::size_t total_components = 0;
  bool framed_records = false;      ///< per-packet framed records were found and removed
  std::size_t packets = 0;          ///< framed records read
  std::size_t lost_bytes = 0;       ///< bytes zero-filled for missing packets
  std::vector<std::string> warnings;
};

struct decoded_capture {
  radar_cube cube;
  decode_report report;
};

/// Payload stream reconstructed from per-packet framed records
/// `[seq u32][payload size u32][byte_count u48][payload]` (formats.md §2.1): payloads placed at
/// their byte_count, gaps zero-filled and counted.
struct unframed_stream {
  std::vector<std::byte> bytes;
  std::size_t packets = 0;
  std::size_t lost_bytes = 0;
  std::size_t out_of_order = 0;
};

/// True when `bytes` starts like a framed record (seq 1, size 1..1472, byte_count 0).
bool looks_framed(std::span<const std::byte> bytes) noexcept;
/// Errors: invalid_capture with the byte offset of the first malformed record.
result<unframed_stream> unframe_records(std::span<const std::byte> bytes);

/// Decodes a header-less int16 stream (framing is removed first when `looks_framed`).
/// Errors: invalid_capture when the stream is empty, shorter than one frame, or the config
/// cannot be decoded in this layout (real samples, HSI header, 3 RX on 2 lanes, ...).
result<decoded_capture> decode_capture(std::span<const std::byte> bytes, const radar_config& cfg,
                                       const capture_layout& layout);

/// Allocation-free per-frame decode for the live path: `frame_bytes` holds exactly one header-less
/// frame (cfg.derived.bytes_per_frame bytes); `out` has loops × channels × samples elements.
/// Returns the number of clipped components. Errors: invalid_capture on a size mismatch.
result<std::size_t> decode_frame(std::span<const std::byte> frame_bytes, const radar_config& cfg,
                                 const capture_layout& layout, std::span<cfloat> out);

/// Inverse of decode_capture (header-less): rounds each component to the nearest int16,
/// saturating at the rails (NaN is written as 0); `clipped` (optional) receives the number of
/// components written at a rail (-32768 or 32767), the same count decode_capture reports.
/// Returns an empty vector when the cube's dimensions or the layout do not fit `cfg` (check with
/// validate_layout).
std::vector<std::byte> encode_capture(const radar_cube& cube, const radar_config& cfg,
                                      const capture_layout& layout, std::size_t* clipped = nullptr);

/// One hypothesis of the layout self-check (formats.md §2.7).
struct layout_hypothesis {
  capture_layout layout;
  double image_rejection_db = 0;  ///< energy in positive over negative beat frequencies
  double peakiness_db = 0;        ///< mean strongest-bin over median-bin power of the spectra
  double score = 0;               ///< image_rejection_db + peakiness_db; higher is better
};

/// Result of `--layout auto`: every hypothesis, best first, and how clearly the best one wins.
struct layout_detection {
  std::vector<layout_hypothesis> hypotheses;
  double margin_db = 0;       ///< best score − second best
  bool confident = false;     ///< margin large enough to trust
  std::string verdict;        ///< one sentence for the user
  const capture_layout& best() const { return hypotheses.front().layout; }
};

/// Runs the self-check over {raw, delaned} × {I first, Q first} × {blocks, interleaved on 2 or
/// 4 lanes} on up to the first 4 frames; hypotheses that decode to the same sample order (e.g.
/// de-laned interleaved on 2 or 4 lanes) are listed once, those that cannot describe the chirp
/// size are left out. Score = image rejection + mean peak-to-median ratio of the range spectra
/// (dB). Errors as decode_capture when nothing decodes.
result<layout_detection> detect_layout(std::span<const std::byte> bytes, const radar_config& cfg);

}  // namespace llmaterial::dsp
