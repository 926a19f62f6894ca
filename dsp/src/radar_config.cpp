#include "llmaterial/dsp/radar_config.hpp"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>

namespace llmaterial::dsp {

const char* to_string(error_kind kind) noexcept {
  switch (kind) {
    case error_kind::invalid_config: return "invalid_config";
    case error_kind::invalid_capture: return "invalid_capture";
    case error_kind::invalid_argument: return "invalid_argument";
    case error_kind::mismatch: return "mismatch";
    case error_kind::no_target: return "no_target";
    case error_kind::internal: return "internal";
  }
  return "internal";
}

namespace {

struct line_tokens {
  int line = 0;
  std::string command;
  std::vector<std::string> args;
};

// Demo commands that configure on-chip processing we do not use. They must parse (a real .cfg
// contains them) but do not change how raw ADC data is laid out or what it means.
const std::set<std::string, std::less<>> accepted_demo_commands = {
    "sensorStop", "sensorStart", "flushCfg", "lowPower", "guiMonitor", "cfarCfg",
    "multiObjBeamForming", "calibDcRangeSig", "clutterRemoval", "compRangeBiasAndRxChanPhase",
    "measureRangeBiasAndRxChanPhase", "aoaFovCfg", "cfarFovCfg", "extendedMaxVelocity",
    "CQRxSatMonitor", "CQSigImgMonitor", "analogMonitor", "bpmCfg", "calibData",
    "configDataPort", "queryDemoStatus", "advFrameCfg", "subFrameCfg", "antGeometry0",
    "antGeometry1", "antPhaseRot", "fovCfg", "dynamicRACfarCfg", "staticRACfarCfg",
    "dynamicRangeAngleCfg", "dynamic2DAngleCfg", "staticRangeAngleCfg", "boundaryBox",
    "sensorPosition", "gatingParam", "stateParam", "allocationParam", "maxAcceleration",
    "trackingCfg", "presenceBoundaryBox", "version", "idlePowerCycle", "mpdBoundaryBox"};

// Argument counts of the commands whose values we use (formats.md §3.2).
const std::map<std::string, std::size_t, std::less<>> arg_counts = {
    {"dfeDataOutputMode", 1}, {"channelCfg", 3}, {"adcCfg", 2},      {"adcbufCfg", 5},
    {"profileCfg", 14},       {"chirpCfg", 8},   {"frameCfg", 7},    {"lvdsStreamCfg", 4}};

class parser {
 public:
  parser(std::string source) : source_(std::move(source)) {}

  std::string where(int line) const { return source_ + ":" + std::to_string(line); }

  tl::unexpected<error> bad(int line, const std::string& what) const {
    return fail(error_kind::invalid_config, where(line) + ": " + what);
  }

  result<double> number(const line_tokens& t, std::size_t i) const {
    const std::string& s = t.args[i];
    double v = 0;
    const char* b = s.data();
    const char* e = s.data() + s.size();
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e || !std::isfinite(v)) {
      return bad(t.line, "argument " + std::to_string(i + 1) + " of " + t.command + " ('" + s +
                             "') is not a number");
    }
    return v;
  }

  // The firmware reads integer arguments with atoi; we are stricter: a fraction where an integer
  // is expected is almost always a column slip, so it is refused rather than truncated.
  result<int> integer(const line_tokens& t, std::size_t i) const {
    auto v = number(t, i);
    if (!v) return tl::unexpected(v.error());
    if (std::floor(*v) != *v || std::fabs(*v) > 2147483647.0) {
      return bad(t.line, "argument " + std::to_string(i + 1) + " of " + t.command + " ('" +
                             t.args[i] + "') must be an integer");
    }
    return static_cast<int>(*v);
  }

 private:
  std::string source_;
};

std::vector<line_tokens> tokenize(std::string_view text) {
  std::vector<line_tokens> out;
  int line_no = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    ++line_no;
    pos = end + 1;
    // The firmware tokenises on space, CR and LF; tabs are accepted too for hand-written files.
    line_tokens t;
    t.line = line_no;
    std::size_t i = 0;
    auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\r'; };
    while (i < line.size()) {
      while (i < line.size() && is_space(line[i])) ++i;
      std::size_t j = i;
      while (j < line.size() && !is_space(line[j])) ++j;
      if (j > i) {
        std::string tok(line.substr(i, j - i));
        if (t.command.empty()) t.command = std::move(tok);
        else t.args.push_back(std::move(tok));
      }
      i = j;
    }
    if (t.command.empty() || t.command[0] == '%') continue;
    out.push_back(std::move(t));
    if (end == text.size()) break;
  }
  return out;
}

std::string fmt(double v, int prec = 4) {
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}

std::string where_line(const std::string& source, int line) { return source + ":" + std::to_string(line); }

std::string hex_mask(int m) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%X", m);
  return buf;
}

}  // namespace

result<radar_config> parse_radar_config(std::string_view text, std::string source,
                                        const config_options& options) {
  parser p(source);
  radar_config cfg;
  cfg.source = source;
  cfg.antenna = options.antenna;

  if (text.find('\0') != std::string_view::npos) {
    return fail(error_kind::invalid_config,
                source + ": contains NUL bytes: this is not a text .cfg file (binary capture given as --cfg?)");
  }
  const auto lines = tokenize(text);
  if (lines.empty()) {
    return fail(error_kind::invalid_config,
                source + ": no commands found (empty file or only comments); expected an mmWave SDK .cfg with "
                         "channelCfg, adcCfg, profileCfg, chirpCfg and frameCfg");
  }

  std::map<std::string, int, std::less<>> seen_line;  // command -> first line
  int profile_count = 0;
  bool have_adcbuf = false;
  for (const auto& t : lines) {
    if (auto it = arg_counts.find(t.command); it != arg_counts.end()) {
      // SDK 3.x commands take a leading subFrameIdx for adcbufCfg/lvdsStreamCfg; the counts in
      // arg_counts include it.
      if (t.args.size() != it->second) {
        return p.bad(t.line, t.command + " takes " + std::to_string(it->second) + " arguments, found " +
                                 std::to_string(t.args.size()));
      }
    } else if (!accepted_demo_commands.contains(t.command)) {
      cfg.warnings.push_back(p.where(t.line) + ": unknown command '" + t.command + "' ignored");
      continue;
    }
    if (!seen_line.contains(t.command)) seen_line[t.command] = t.line;

    if (t.command == "dfeDataOutputMode") {
      auto m = p.integer(t, 0);
      if (!m) return tl::unexpected(m.error());
      if (*m != 1) {
        return p.bad(t.line, "dfeDataOutputMode " + std::to_string(*m) +
                                 " is not supported: only frame mode (1) has the fixed chirp/frame layout "
                                 "the decoder needs");
      }
    } else if (t.command == "channelCfg") {
      auto rx = p.integer(t, 0), tx = p.integer(t, 1), casc = p.integer(t, 2);
      if (!rx) return tl::unexpected(rx.error());
      if (!tx) return tl::unexpected(tx.error());
      if (!casc) return tl::unexpected(casc.error());
      if (*rx <= 0 || *rx > 15) return p.bad(t.line, "channelCfg rxChannelEn " + std::to_string(*rx) + " must be a non-empty mask of RX0..RX3 (1..15)");
      if (*tx <= 0 || *tx > 7) return p.bad(t.line, "channelCfg txChannelEn " + std::to_string(*tx) + " must be a non-empty mask of TX0..TX2 (1..7)");
      if (*casc != 0) return p.bad(t.line, "channelCfg cascading " + std::to_string(*casc) + " is not supported (single chip only: use 0)");
      cfg.rx_mask = *rx;
      cfg.tx_mask = *tx;
    } else if (t.command == "adcCfg") {
      auto bits = p.integer(t, 0), fmtc = p.integer(t, 1);
      if (!bits) return tl::unexpected(bits.error());
      if (!fmtc) return tl::unexpected(fmtc.error());
      if (*bits < 0 || *bits > 2) return p.bad(t.line, "adcCfg numADCBits " + std::to_string(*bits) + " must be 0 (12-bit), 1 (14-bit) or 2 (16-bit)");
      if (*fmtc < 0 || *fmtc > 2) return p.bad(t.line, "adcCfg adcOutputFmt " + std::to_string(*fmtc) + " must be 0 (real), 1 (complex 1x) or 2 (complex 2x)");
      cfg.adc_bits_code = *bits;
      cfg.adc_output_fmt = *fmtc;
      if (*bits != 2) {
        cfg.warnings.push_back(p.where(t.line) + ": " + (*bits == 0 ? "12" : "14") +
                               "-bit ADC samples are not sign-extended by the DCA1000; use adcCfg 2 1 (16-bit)");
      }
    } else if (t.command == "adcbufCfg") {
      int v[5];
      for (std::size_t i = 0; i < 5; ++i) {
        auto x = p.integer(t, i);
        if (!x) return tl::unexpected(x.error());
        v[i] = *x;
      }
      if (v[1] != 0 && v[1] != 1) return p.bad(t.line, "adcbufCfg adcOutputFmt must be 0 (complex) or 1 (real)");
      if (v[2] != 0 && v[2] != 1) return p.bad(t.line, "adcbufCfg SampleSwap must be 0 (I in LSB, I first) or 1 (Q in LSB, Q first)");
      if (v[3] != 0 && v[3] != 1) return p.bad(t.line, "adcbufCfg ChanInterleave must be 0 (interleaved) or 1 (non-interleaved)");
      cfg.adcbuf_real = v[1];
      cfg.q_first = v[2] == 1;
      cfg.interleaved = v[3] == 0;
      have_adcbuf = true;
    } else if (t.command == "lvdsStreamCfg") {
      auto hdr = p.integer(t, 1), dfmt = p.integer(t, 2), sw = p.integer(t, 3);
      if (!hdr) return tl::unexpected(hdr.error());
      if (!dfmt) return tl::unexpected(dfmt.error());
      if (!sw) return tl::unexpected(sw.error());
      cfg.lvds_header = *hdr != 0;
      cfg.lvds_data_fmt = *dfmt;
      if (*dfmt != 1) {
        return p.bad(t.line, "lvdsStreamCfg dataFmt " + std::to_string(*dfmt) +
                                 " does not stream plain ADC samples; use lvdsStreamCfg -1 0 1 0");
      }
      if (*sw != 0 && *hdr == 0) {
        return p.bad(t.line, "lvdsStreamCfg: software (point cloud) streaming with the header disabled is rejected "
                             "by the firmware; use lvdsStreamCfg -1 0 1 0");
      }
    } else if (t.command == "profileCfg") {
      ++profile_count;
      profile_cfg& pr = cfg.profile;
      double v[14];
      for (std::size_t i = 0; i < 14; ++i) {
        auto x = p.number(t, i);
        if (!x) return tl::unexpected(x.error());
        v[i] = *x;
      }
      pr.profile_id = static_cast<int>(v[0]);
      pr.start_freq_ghz = v[1];
      pr.idle_time_us = v[2];
      pr.adc_start_time_us = v[3];
      pr.ramp_end_time_us = v[4];
      pr.tx_out_power_backoff = static_cast<int>(v[5]);
      pr.tx_phase_shifter = static_cast<int>(v[6]);
      pr.freq_slope_mhz_per_us = v[7];
      pr.tx_start_time_us = v[8];
      pr.num_adc_samples = static_cast<int>(v[9]);
      pr.dig_out_sample_rate_ksps = static_cast<int>(v[10]);
      pr.hpf_corner1 = static_cast<int>(v[11]);
      pr.hpf_corner2 = static_cast<int>(v[12]);
      pr.rx_gain = static_cast<int>(v[13]);
      if (v[9] != std::floor(v[9])) return p.bad(t.line, "profileCfg numAdcSamples must be an integer");
      if (pr.start_freq_ghz <= 0) return p.bad(t.line, "profileCfg startFreq " + fmt(pr.start_freq_ghz) + " GHz must be positive");
      if (pr.freq_slope_mhz_per_us <= 0) return p.bad(t.line, "profileCfg freqSlopeConst " + fmt(pr.freq_slope_mhz_per_us) + " MHz/us must be positive (down-chirps are not supported)");
      if (pr.num_adc_samples < 2 || pr.num_adc_samples > 2048) return p.bad(t.line, "profileCfg numAdcSamples " + std::to_string(pr.num_adc_samples) + " must be in 2..2048");
      if (pr.dig_out_sample_rate_ksps < 2000 || pr.dig_out_sample_rate_ksps > 25000) return p.bad(t.line, "profileCfg digOutSampleRate " + std::to_string(pr.dig_out_sample_rate_ksps) + " ksps outside the device range 2000..25000");
      if (pr.idle_time_us < 0 || pr.adc_start_time_us < 0 || pr.ramp_end_time_us <= 0) return p.bad(t.line, "profileCfg times must be non-negative and rampEndTime positive");
      if (pr.idle_time_us > 5242.87) return p.bad(t.line, "profileCfg idleTime " + fmt(pr.idle_time_us) + " us exceeds the device limit 5242.87 us");
      if (pr.adc_start_time_us > 40.95) return p.bad(t.line, "profileCfg adcStartTime " + fmt(pr.adc_start_time_us) + " us exceeds the device limit 40.95 us");
    } else if (t.command == "chirpCfg") {
      chirp_cfg c;
      int iv[3];
      for (std::size_t i = 0; i < 3; ++i) {
        auto x = p.integer(t, i);
        if (!x) return tl::unexpected(x.error());
        iv[i] = *x;
      }
      c.start_idx = iv[0];
      c.end_idx = iv[1];
      c.profile_id = iv[2];
      double dv[4];
      for (std::size_t i = 0; i < 4; ++i) {
        auto x = p.number(t, 3 + i);
        if (!x) return tl::unexpected(x.error());
        dv[i] = *x;
      }
      c.start_freq_var_hz = dv[0];
      c.freq_slope_var_khz_per_us = dv[1];
      c.idle_time_var_us = dv[2];
      c.adc_start_time_var_us = dv[3];
      auto m = p.integer(t, 7);
      if (!m) return tl::unexpected(m.error());
      c.tx_mask = *m;
      if (c.start_idx < 0 || c.end_idx > 511 || c.end_idx < c.start_idx) return p.bad(t.line, "chirpCfg index range " + std::to_string(c.start_idx) + ".." + std::to_string(c.end_idx) + " must satisfy 0 <= start <= end <= 511");
      if (c.tx_mask <= 0 || c.tx_mask > 7) return p.bad(t.line, "chirpCfg txEnable " + std::to_string(c.tx_mask) + " must be a non-empty mask of TX0..TX2 (1..7)");
      if (dv[0] != 0 || dv[1] != 0 || dv[2] != 0 || dv[3] != 0) {
        cfg.warnings.push_back(p.where(t.line) + ": per-chirp variations (start frequency, slope, idle or ADC start) are ignored: every chirp is processed with the profile's values");
      }
      // Remember the line for later cross-checks against channelCfg.
      cfg.chirps.push_back(c);
      seen_line["chirpCfg#" + std::to_string(cfg.chirps.size() - 1)] = t.line;
    } else if (t.command == "frameCfg") {
      frame_cfg& f = cfg.frame;
      int iv[4];
      for (std::size_t i = 0; i < 4; ++i) {
        auto x = p.integer(t, i);
        if (!x) return tl::unexpected(x.error());
        iv[i] = *x;
      }
      f.chirp_start_idx = iv[0];
      f.chirp_end_idx = iv[1];
      f.num_loops = iv[2];
      f.num_frames = iv[3];
      auto per = p.number(t, 4);
      if (!per) return tl::unexpected(per.error());
      f.periodicity_ms = *per;
      auto trig = p.integer(t, 5);
      if (!trig) return tl::unexpected(trig.error());
      f.trigger_select = *trig;
      auto del = p.number(t, 6);
      if (!del) return tl::unexpected(del.error());
      f.trigger_delay_ms = *del;
      if (f.chirp_start_idx < 0 || f.chirp_end_idx > 511 || f.chirp_end_idx < f.chirp_start_idx) return p.bad(t.line, "frameCfg chirp range " + std::to_string(f.chirp_start_idx) + ".." + std::to_string(f.chirp_end_idx) + " must satisfy 0 <= start <= end <= 511");
      if (f.num_loops < 1 || f.num_loops > 255) return p.bad(t.line, "frameCfg numLoops " + std::to_string(f.num_loops) + " must be in 1..255");
      if (f.num_frames < 0 || f.num_frames > 65535) return p.bad(t.line, "frameCfg numFrames " + std::to_string(f.num_frames) + " must be in 0..65535 (0 = infinite)");
      if (f.periodicity_ms <= 0) return p.bad(t.line, "frameCfg framePeriodicity must be positive");
    }
  }

  // --- Presence of what the raw layout depends on.
  for (const char* req : {"channelCfg", "adcCfg", "profileCfg", "frameCfg"}) {
    if (!seen_line.contains(req)) {
      return fail(error_kind::invalid_config, source + ": missing " + req + " (required to know the capture's dimensions)");
    }
  }
  if (cfg.chirps.empty()) {
    return fail(error_kind::invalid_config, source + ": missing chirpCfg (required to know which TX fires in each chirp)");
  }
  if (profile_count > 1) {
    return fail(error_kind::invalid_config, where_line(source, seen_line["profileCfg"]) + ": several profileCfg lines: only single-profile configurations are supported");
  }
  if (!have_adcbuf) {
    cfg.warnings.push_back(source + ": no adcbufCfg: assuming complex, I first, non-interleaved (mmWave Studio defaults); the SDK demo streams Q first");
  }

  const int cfg_line_profile = seen_line["profileCfg"];
  const int cfg_line_channel = seen_line["channelCfg"];
  const int cfg_line_frame = seen_line["frameCfg"];
  profile_cfg& pr = cfg.profile;

  // --- Cross-checks.
  if (cfg.adc_output_fmt == 0 || cfg.adcbuf_real == 1) {
    cfg.derived.complex_samples = false;
  }
  for (std::size_t i = 0; i < cfg.chirps.size(); ++i) {
    const auto& c = cfg.chirps[i];
    const int line = seen_line["chirpCfg#" + std::to_string(i)];
    if (c.profile_id != pr.profile_id) {
      return fail(error_kind::invalid_config, where_line(source, line) + ": chirpCfg refers to profile " + std::to_string(c.profile_id) + " but only profile " + std::to_string(pr.profile_id) + " is defined (line " + std::to_string(cfg_line_profile) + ")");
    }
    if ((c.tx_mask & ~cfg.tx_mask) != 0) {
      return fail(error_kind::invalid_config, where_line(source, line) + ": chirpCfg TX mask " + hex_mask(c.tx_mask) + " uses a TX that channelCfg (line " + std::to_string(cfg_line_channel) + ", txChannelEn " + hex_mask(cfg.tx_mask) + ") does not enable");
    }
  }
  for (std::size_t i = 0; i < cfg.chirps.size(); ++i) {
    for (std::size_t j = i + 1; j < cfg.chirps.size(); ++j) {
      const auto &a = cfg.chirps[i], &b = cfg.chirps[j];
      if (a.start_idx <= b.end_idx && b.start_idx <= a.end_idx) {
        return fail(error_kind::invalid_config, where_line(source, seen_line["chirpCfg#" + std::to_string(j)]) + ": chirpCfg range " + std::to_string(b.start_idx) + ".." + std::to_string(b.end_idx) + " overlaps the chirpCfg on line " + std::to_string(seen_line["chirpCfg#" + std::to_string(i)]));
      }
    }
  }

  const frame_cfg& fr = cfg.frame;
  const int num_rx = std::popcount(static_cast<unsigned>(cfg.rx_mask));
  if (num_rx == 3 && !cfg.interleaved) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_channel) + ": 3 RX enabled (rxChannelEn " + hex_mask(cfg.rx_mask) + "); 2-lane devices (xWR16xx/18xx/68xx) support 1, 2 or 4 RX");
  }

  // --- Device quantisation (formats.md §3.3). 60 GHz parts use scale 2.7, 77 GHz parts 3.6.
  derived_params& d = cfg.derived;
  const bool band77 = pr.start_freq_ghz >= 70.0;
  d.freq_scale_factor = band77 ? 3.6 : 2.7;
  const double two26 = 67108864.0;
  if (band77) {
    if (pr.start_freq_ghz < 76.0 || pr.start_freq_ghz > 81.0) return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": startFreq " + fmt(pr.start_freq_ghz) + " GHz is outside the 76-81 GHz band");
  } else if (pr.start_freq_ghz < 57.0 || pr.start_freq_ghz > 64.0) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": startFreq " + fmt(pr.start_freq_ghz) + " GHz is outside the 57-64 GHz band of 60 GHz devices (77 GHz devices: 76-81 GHz)");
  }
  const double start_code = std::trunc(pr.start_freq_ghz * two26 / d.freq_scale_factor);
  d.start_freq_hz = start_code * d.freq_scale_factor / two26 * 1e9;
  const double slope_den = d.freq_scale_factor * 1e3 * 900.0;
  const double slope_code = std::trunc(pr.freq_slope_mhz_per_us * two26 / slope_den);
  if (slope_code < 1 || slope_code > 6905) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": freqSlopeConst " + fmt(pr.freq_slope_mhz_per_us) + " MHz/us quantises to code " + fmt(slope_code, 8) + ", outside 1..6905 (max ~250 MHz/us)");
  }
  const double slope_mhz_us = slope_code * slope_den / two26;
  d.slope_hz_per_s = slope_mhz_us * 1e12;
  auto q10ns = [](double us) { return std::trunc(us * 100.0 + 1e-9) / 100.0; };
  const double idle_us = q10ns(pr.idle_time_us);
  const double adc_start_us = q10ns(pr.adc_start_time_us);
  const double ramp_end_us = q10ns(pr.ramp_end_time_us);
  d.sample_rate_hz = pr.dig_out_sample_rate_ksps * 1e3;
  d.num_samples = pr.num_adc_samples;
  d.num_rx = num_rx;
  d.num_slots = fr.chirp_end_idx - fr.chirp_start_idx + 1;
  d.num_loops = fr.num_loops;
  d.num_virtual = d.num_slots * d.num_rx;
  d.adc_start_s = adc_start_us * 1e-6;
  d.ramp_end_s = ramp_end_us * 1e-6;
  d.chirp_period_s = (idle_us + ramp_end_us) * 1e-6;
  d.loop_period_s = d.num_slots * d.chirp_period_s;
  const double window_s = d.num_samples / d.sample_rate_hz;
  if (d.adc_start_s + window_s > d.ramp_end_s + 1e-12) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": the ADC window (adcStartTime " + fmt(adc_start_us) + " us + " + std::to_string(d.num_samples) + " samples at " + fmt(d.sample_rate_hz / 1e6) + " Msps = " + fmt(adc_start_us + window_s * 1e6) + " us) ends past rampEndTime " + fmt(ramp_end_us) + " us");
  }
  d.adc_start_freq_hz = d.start_freq_hz + d.slope_hz_per_s * d.adc_start_s;
  d.centre_freq_hz = d.adc_start_freq_hz + d.slope_hz_per_s * window_s / 2.0;
  d.wavelength_m = speed_of_light_mps / d.centre_freq_hz;
  d.ramp_bandwidth_hz = d.slope_hz_per_s * d.ramp_end_s;
  d.sampled_bandwidth_hz = d.slope_hz_per_s * window_s;
  d.range_resolution_m = speed_of_light_mps / (2.0 * d.sampled_bandwidth_hz);
  d.range_bin_m = d.range_resolution_m;
  d.max_range_m = speed_of_light_mps * d.sample_rate_hz / (2.0 * d.slope_hz_per_s) * (d.complex_samples ? 1.0 : 0.5);
  d.max_range_usable_m = 0.8 * d.max_range_m;
  d.max_velocity_mps = d.wavelength_m / (4.0 * d.loop_period_s);
  d.velocity_resolution_mps = d.wavelength_m / (2.0 * d.num_loops * d.loop_period_s);
  d.frame_active_s = d.num_loops * d.loop_period_s;
  d.bytes_per_chirp = static_cast<std::size_t>(d.complex_samples ? 4 : 2) * d.num_samples * d.num_rx;
  d.bytes_per_frame = d.bytes_per_chirp * d.num_slots * d.num_loops;

  // The sweep must stay in one VCO range (formats.md §3.3): 57-60.75 or 60-64 GHz on xWR6843.
  const double sweep_lo = d.start_freq_hz / 1e9, sweep_hi = (d.start_freq_hz + d.ramp_bandwidth_hz) / 1e9;
  if (!band77) {
    // 1 MHz slack: the start code is truncated, so "60 GHz" is realised 40 Hz below 60 GHz.
    const double tol = 1e-3;
    const bool vco1 = sweep_lo >= 57.0 - tol && sweep_hi <= 60.75 + tol;
    const bool vco2 = sweep_lo >= 60.0 - tol && sweep_hi <= 64.0 + tol;
    if (!vco1 && !vco2) {
      return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": the ramp sweeps " + fmt(sweep_lo, 5) + "-" + fmt(sweep_hi, 5) + " GHz, which leaves both VCO ranges of 60 GHz devices (57-60.75 and 60-64 GHz); shorten rampEndTime or lower the slope");
    }
  } else if (sweep_hi > 81.0 + 1e-3) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_profile) + ": the ramp sweeps up to " + fmt(sweep_hi, 5) + " GHz, past the 81 GHz band edge");
  }
  if (d.frame_active_s * 1e3 > fr.periodicity_ms + 1e-9) {
    return fail(error_kind::invalid_config, where_line(source, cfg_line_frame) + ": the frame's chirps take " + fmt(d.frame_active_s * 1e3) + " ms (" + std::to_string(d.num_loops) + " loops x " + std::to_string(d.num_slots) + " chirps x " + fmt(d.chirp_period_s * 1e6) + " us), longer than framePeriodicity " + fmt(fr.periodicity_ms) + " ms");
  }
  if (d.complex_samples && cfg.adc_output_fmt == 1 && d.sample_rate_hz > 12.5e6 && !band77) {
    cfg.warnings.push_back(where_line(source, cfg_line_profile) + ": complex 1x sampling above 12.5 Msps exceeds the xWR6843's IF bandwidth");
  }

  // --- Virtual channels: the TX of each slot comes from the chirpCfg masks (never assume order).
  const auto& ant = cfg.antenna;
  std::vector<int> rx_list;
  for (int r = 0; r < 4; ++r)
    if (cfg.rx_mask & (1 << r)) rx_list.push_back(r);
  for (int k = 0; k < d.num_slots; ++k) {
    const int chirp_idx = fr.chirp_start_idx + k;
    const chirp_cfg* owner = nullptr;
    for (const auto& c : cfg.chirps)
      if (chirp_idx >= c.start_idx && chirp_idx <= c.end_idx) owner = &c;
    if (!owner) {
      return fail(error_kind::invalid_config, where_line(source, cfg_line_frame) + ": frameCfg uses chirp " + std::to_string(chirp_idx) + " but no chirpCfg defines it");
    }
    // Several TX firing together act as one source at their phase centre (mean position).
    double tx_x = 0, tx_z = 0;
    int n_tx = 0, first_tx = -1;
    for (int t = 0; t < 3; ++t) {
      if (owner->tx_mask & (1 << t)) {
        tx_x += ant.tx_xz[t][0];
        tx_z += ant.tx_xz[t][1];
        if (first_tx < 0) first_tx = t;
        ++n_tx;
      }
    }
    tx_x /= n_tx;
    tx_z /= n_tx;
    for (std::size_t r = 0; r < rx_list.size(); ++r) {
      virtual_channel vc;
      vc.slot = k;
      vc.tx = first_tx;
      vc.tx_mask = owner->tx_mask;
      vc.rx = rx_list[r];
      vc.x_m = (tx_x + ant.rx_xz[rx_list[r]][0]) * ant.spacing_m;
      vc.z_m = (tx_z + ant.rx_xz[rx_list[r]][1]) * ant.spacing_m;
      cfg.channels.push_back(vc);
    }
  }
  return cfg;
}

std::vector<int> radar_config::azimuth_channels() const {
  // Group by elevation row; the row with the most distinct x positions is the azimuth array.
  std::map<long, std::vector<int>> rows;
  for (std::size_t v = 0; v < channels.size(); ++v) {
    const long key = std::lround(channels[v].z_m / (antenna.spacing_m * 0.5));
    rows[key].push_back(static_cast<int>(v));
  }
  std::vector<int> best;
  for (auto& [z, idx] : rows) {
    std::sort(idx.begin(), idx.end(), [&](int a, int b) { return channels[a].x_m < channels[b].x_m; });
    std::vector<int> unique;
    for (int v : idx) {
      if (unique.empty() || std::fabs(channels[v].x_m - channels[unique.back()].x_m) > 1e-9) unique.push_back(v);
    }
    if (unique.size() > best.size()) best = unique;
  }
  return best;
}

std::string radar_config::fingerprint_text() const {
  std::ostringstream os;
  os << std::setprecision(12);
  os << "start_freq_hz=" << derived.start_freq_hz << "\n"
     << "slope_hz_per_s=" << derived.slope_hz_per_s << "\n"
     << "idle_time_us=" << profile.idle_time_us << "\n"
     << "adc_start_time_us=" << profile.adc_start_time_us << "\n"
     << "ramp_end_time_us=" << profile.ramp_end_time_us << "\n"
     << "tx_out_power_backoff=" << profile.tx_out_power_backoff << "\n"
     << "tx_phase_shifter=" << profile.tx_phase_shifter << "\n"
     << "num_adc_samples=" << profile.num_adc_samples << "\n"
     << "sample_rate_ksps=" << profile.dig_out_sample_rate_ksps << "\n"
     << "hpf=" << profile.hpf_corner1 << "," << profile.hpf_corner2 << "\n"
     << "rx_gain=" << profile.rx_gain << "\n"
     << "rx_mask=" << rx_mask << "\n"
     << "tx_mask=" << tx_mask << "\n"
     << "adc_bits=" << adc_bits_code << "\n"
     << "num_loops=" << frame.num_loops << "\n"
     << "chirp_slots=";
  for (int k = 0; k < derived.num_slots; ++k) {
    os << (k ? "," : "") << channels[static_cast<std::size_t>(k * derived.num_rx)].tx_mask;
  }
  os << "\n";
  return os.str();
}

std::string radar_config::fingerprint() const {
  // FNV-1a 64: stable across platforms and builds, which std::hash is not.
  const std::string text = fingerprint_text();
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string radar_config::summary() const {
  const auto& d = derived;
  std::ostringstream os;
  os << std::fixed;
  os << "config " << source << "\n";
  os << std::setprecision(3) << "  start " << d.start_freq_hz / 1e9 << " GHz, slope " << d.slope_hz_per_s / 1e12
     << " MHz/us (realised), " << d.num_samples << " samples at " << d.sample_rate_hz / 1e6 << " Msps\n";
  os << "  sampled bandwidth " << d.sampled_bandwidth_hz / 1e9 << " GHz -> range resolution "
     << d.range_resolution_m * 100 << " cm, max range " << d.max_range_m << " m (" << d.max_range_usable_m
     << " m at 80 % IF)\n";
  os << "  " << d.num_slots << " TX slots x " << d.num_rx << " RX = " << d.num_virtual << " virtual channels, "
     << d.num_loops << " loops; v_max +-" << d.max_velocity_mps << " m/s, dv " << d.velocity_resolution_mps
     << " m/s; lambda " << d.wavelength_m * 1e3 << " mm\n";
  os << "  " << d.bytes_per_chirp << " B per chirp, " << d.bytes_per_frame << " B per frame\n";
  return os.str();
}

}  // namespace llmaterial::dsp
