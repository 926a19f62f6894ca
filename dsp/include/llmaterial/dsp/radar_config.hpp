#pragma once
/// TI mmWave SDK `.cfg` parsing, device quantisation and derived radar quantities
/// (formats.md §3; conventions.md §1–2). Value types only; parsing works on text, not files.
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "llmaterial/dsp/error.hpp"

namespace llmaterial::dsp {

inline constexpr double speed_of_light_mps = 299'792'458.0;

/// `profileCfg` as written in the file (SDK units).
struct profile_cfg {
  int profile_id = 0;
  double start_freq_ghz = 0;
  double idle_time_us = 0;
  double adc_start_time_us = 0;
  double ramp_end_time_us = 0;
  int tx_out_power_backoff = 0;
  int tx_phase_shifter = 0;
  double freq_slope_mhz_per_us = 0;
  double tx_start_time_us = 0;
  int num_adc_samples = 0;
  int dig_out_sample_rate_ksps = 0;
  int hpf_corner1 = 0;
  int hpf_corner2 = 0;
  int rx_gain = 0;  ///< raw code: bits 5:0 VGA gain dB, bits 7:6 RF gain target
};

/// One `chirpCfg` line.
struct chirp_cfg {
  int start_idx = 0;
  int end_idx = 0;
  int profile_id = 0;
  double start_freq_var_hz = 0;
  double freq_slope_var_khz_per_us = 0;
  double idle_time_var_us = 0;
  double adc_start_time_var_us = 0;
  int tx_mask = 0;  ///< bit i = TXi
};

/// `frameCfg`.
struct frame_cfg {
  int chirp_start_idx = 0;
  int chirp_end_idx = 0;
  int num_loops = 0;
  int num_frames = 0;  ///< 0 = infinite
  double periodicity_ms = 0;
  int trigger_select = 1;
  double trigger_delay_ms = 0;
};

/// Element positions of the board, in units of the element spacing `d` (conventions.md §1):
/// x = azimuth (positive toward +x), z = elevation (positive up).
struct antenna_geometry {
  std::string name = "iwr6843isk";
  std::array<std::array<double, 2>, 3> tx_xz{{{0, -1}, {2, 0}, {4, -1}}};
  std::array<std::array<double, 2>, 4> rx_xz{{{0, 0}, {1, 0}, {2, 0}, {3, 0}}};
  double spacing_m = 2.418e-3;  ///< d; half a wavelength at 62 GHz by default
};

/// One virtual channel v = k·R + r (conventions.md §1).
struct virtual_channel {
  int slot = 0;       ///< chirp slot k within the loop
  int tx = -1;        ///< TX index of the slot (lowest set bit when several TX fire together)
  int tx_mask = 0;    ///< the slot's full chirpCfg mask
  int rx = 0;         ///< physical RX index
  double x_m = 0;     ///< virtual azimuth position: x_tx + x_rx (metres; sum, as the round trip sees it)
  double z_m = 0;     ///< virtual elevation position: z_tx + z_rx (metres)
};

/// Quantities the device really uses and everything derived from them (formats.md §3.3–3.4).
struct derived_params {
  double freq_scale_factor = 2.7;     ///< 2.7 for 60 GHz parts, 3.6 for 77 GHz parts
  double start_freq_hz = 0;           ///< realised start frequency
  double slope_hz_per_s = 0;          ///< realised slope (66 MHz/us -> 65.974 MHz/us)
  double sample_rate_hz = 0;
  int num_samples = 0;                ///< N complex (or real) samples per chirp
  int num_rx = 0;                     ///< R enabled RX
  int num_slots = 0;                  ///< Nc chirps per loop (TX slots)
  int num_loops = 0;                  ///< L
  int num_virtual = 0;                ///< Nc·R
  double adc_start_s = 0;
  double ramp_end_s = 0;
  double chirp_period_s = 0;          ///< Tc = idle + rampEnd
  double loop_period_s = 0;           ///< T_r = Nc·Tc (same-TX repetition)
  double adc_start_freq_hz = 0;       ///< f_adc = f_start + S·adcStartTime
  double centre_freq_hz = 0;          ///< centre of the sampled sweep
  double wavelength_m = 0;            ///< c / centre_freq
  double ramp_bandwidth_hz = 0;       ///< S·rampEndTime
  double sampled_bandwidth_hz = 0;    ///< B_s = S·N/fs
  double range_resolution_m = 0;      ///< c / (2·B_s)
  double range_bin_m = 0;             ///< bin spacing for an N-point FFT (= range_resolution_m)
  double max_range_m = 0;             ///< c·fs/(2S) for complex sampling (all bins positive)
  double max_range_usable_m = 0;      ///< 80 % IF convention of TI's tools
  double max_velocity_mps = 0;        ///< λ/(4·T_r)
  double velocity_resolution_mps = 0; ///< λ/(2·L·T_r)
  double frame_active_s = 0;          ///< L·Nc·Tc
  std::size_t bytes_per_chirp = 0;    ///< one chirp of all enabled RX, 16-bit samples
  std::size_t bytes_per_frame = 0;
  bool complex_samples = true;
};

/// A parsed, validated and quantised radar configuration.
struct radar_config {
  std::string source;        ///< file name (or "<text>") for messages
  int rx_mask = 0;           ///< channelCfg rxChannelEn
  int tx_mask = 0;           ///< channelCfg txChannelEn
  int adc_bits_code = 2;     ///< adcCfg numADCBits: 0 12-bit, 1 14-bit, 2 16-bit
  int adc_output_fmt = 1;    ///< adcCfg: 0 real, 1 complex 1x, 2 complex 2x
  int adcbuf_real = 0;       ///< adcbufCfg adcOutputFmt: 0 complex, 1 real
  bool q_first = false;      ///< adcbufCfg SampleSwap = 1 (SDK demo default) -> Q first in the stream
  bool interleaved = false;  ///< adcbufCfg ChanInterleave = 0 (xWR14xx channel-interleaved)
  bool lvds_header = false;  ///< lvdsStreamCfg enableHeader
  int lvds_data_fmt = 1;
  profile_cfg profile;
  std::vector<chirp_cfg> chirps;
  frame_cfg frame;
  antenna_geometry antenna;
  std::vector<virtual_channel> channels;  ///< size num_virtual, index v = k·R + r
  derived_params derived;
  std::vector<std::string> warnings;      ///< accepted but worth telling (e.g. unknown command)

  /// Indices into `channels` of the azimuth ULA (the row with the most elements, sorted by x).
  std::vector<int> azimuth_channels() const;
  /// RF-chain fingerprint: profile, chirps and their TX masks, loops, enabled TX/RX, RX gain.
  /// Byte layout and I/Q order are deliberately not part of it (conventions.md §6).
  std::string fingerprint() const;
  /// The canonical text the fingerprint hashes, one `key=value` per line, so a mismatch can be
  /// explained field by field.
  std::string fingerprint_text() const;
  /// Human-readable multi-line summary (resolutions, limits, sizes) for `--help`-style output.
  std::string summary() const;
};

/// Options that are not in a TI .cfg but change its meaning.
struct config_options {
  antenna_geometry antenna;  ///< board geometry and element spacing
};

/// Parses mmWave SDK CLI text. `source` names the file in messages ("radar.cfg:12: ...").
/// Errors: invalid_config with file:line and the reason for malformed or inconsistent input.
result<radar_config> parse_radar_config(std::string_view text, std::string source = "<cfg>",
                                        const config_options& options = {});

}  // namespace llmaterial::dsp
