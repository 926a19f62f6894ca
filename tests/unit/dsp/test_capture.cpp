#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/radar_config.hpp"

using namespace llmaterial::dsp;

namespace {

// A config built by hand, so the codec tests do not depend on the .cfg parser.
radar_config make_cfg(int samples, int rx, int slots, int loops, bool q_first = false,
                      bool interleaved = false) {
  radar_config cfg;
  cfg.source = "test.cfg";
  cfg.rx_mask = (1 << rx) - 1;
  cfg.tx_mask = 1;
  cfg.q_first = q_first;
  cfg.interleaved = interleaved;
  auto& d = cfg.derived;
  d.num_samples = samples;
  d.num_rx = rx;
  d.num_slots = slots;
  d.num_loops = loops;
  d.num_virtual = slots * rx;
  d.bytes_per_chirp = 4 * static_cast<std::size_t>(samples) * rx;
  d.bytes_per_frame = d.bytes_per_chirp * slots * loops;
  for (int k = 0; k < slots; ++k) {
    for (int r = 0; r < rx; ++r) {
      virtual_channel ch;
      ch.slot = k;
      ch.tx = k;
      ch.tx_mask = 1 << k;
      ch.rx = r;
      cfg.channels.push_back(ch);
    }
  }
  return cfg;
}

radar_cube random_cube(const radar_config& cfg, int frames, unsigned seed) {
  radar_cube cube(frames, cfg.derived.num_loops, cfg.derived.num_virtual, cfg.derived.num_samples);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> value(-32768, 32767);
  for (auto& x : cube.data) {
    x = cfloat(static_cast<float>(value(rng)), static_cast<float>(value(rng)));
  }
  return cube;
}

std::vector<capture_layout> every_layout() {
  std::vector<capture_layout> out;
  for (lane_layout lanes : {lane_layout::raw, lane_layout::delaned}) {
    for (iq_order iq : {iq_order::i_first, iq_order::q_first}) {
      for (int num_lanes : {2, 4}) {
        for (bool interleaved : {false, true}) out.push_back({lanes, iq, num_lanes, interleaved});
      }
    }
  }
  return out;
}

void put_i16(std::vector<std::byte>& bytes, std::size_t offset, std::int16_t v) {
  const auto u = static_cast<std::uint16_t>(v);
  bytes.at(offset) = static_cast<std::byte>(u & 0xff);
  bytes.at(offset + 1) = static_cast<std::byte>(u >> 8);
}

void put_le(std::vector<std::byte>& out, std::uint64_t v, int n) {
  for (int i = 0; i < n; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xff));
}

std::vector<std::byte> record(std::uint32_t seq, std::uint64_t byte_count,
                              std::span<const std::byte> payload) {
  std::vector<std::byte> out;
  put_le(out, seq, 4);
  put_le(out, payload.size(), 4);
  put_le(out, byte_count, 6);
  out.insert(out.end(), payload.begin(), payload.end());
  return out;
}

void round_trip(const capture_layout& layout, int samples, int rx, int slots) {
  SCOPED_TRACE(to_string(layout) + " N=" + std::to_string(samples) + " R=" + std::to_string(rx) +
               " slots=" + std::to_string(slots));
  const auto cfg = make_cfg(samples, rx, slots, 3);
  const auto cube = random_cube(cfg, 2, static_cast<unsigned>(samples * 131 + rx * 17 + slots));
  std::size_t clipped = 0;
  const auto bytes = encode_capture(cube, cfg, layout, &clipped);
  ASSERT_EQ(bytes.size(), 2 * cfg.derived.bytes_per_frame);
  auto decoded = decode_capture(bytes, cfg, layout);
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded->report.frames, 2u);
  EXPECT_EQ(decoded->report.dropped_bytes, 0u);
  EXPECT_TRUE(decoded->report.warnings.empty());
  EXPECT_EQ(decoded->report.clipped_samples, clipped);
  EXPECT_EQ(decoded->report.total_components, 2 * cube.data.size());
  ASSERT_EQ(decoded->cube.data.size(), cube.data.size());
  EXPECT_TRUE(decoded->cube.data == cube.data);
  EXPECT_EQ(decoded->cube.frames, 2);
  EXPECT_EQ(decoded->cube.loops, 3);
  EXPECT_EQ(decoded->cube.channels, slots * rx);
  EXPECT_EQ(decoded->cube.samples, samples);
  // The live path decodes frame by frame with the same result.
  std::vector<cfloat> frame(cube.frame_size());
  auto one = decode_frame(std::span(bytes).first(cfg.derived.bytes_per_frame), cfg, layout, frame);
  ASSERT_TRUE(one) << one.error().message;
  EXPECT_TRUE(std::equal(frame.begin(), frame.end(), cube.frame(0).begin()));
}

void round_trip_all(lane_layout lanes, bool interleaved) {
  for (const auto& layout : every_layout()) {
    if (layout.lanes != lanes || layout.interleaved != interleaved) continue;
    for (int rx : {1, 2, 4}) {
      for (int slots : {1, 3}) round_trip(layout, 8, rx, slots);
    }
    if (interleaved) {
      round_trip(layout, 8, 3, 3);
      round_trip(layout, 7, 3, 1);  // interleave has no lane groups along time: odd N is fine
    }
  }
}

// --- FFT and captures for the spectral tests ---------------------------------------------

void fft(std::vector<std::complex<double>>& x) {
  const std::size_t n = x.size();
  for (std::size_t i = 1, j = 0; i < n; ++i) {
    std::size_t bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) std::swap(x[i], x[j]);
  }
  for (std::size_t len = 2; len <= n; len <<= 1) {
    const auto w = std::polar(1.0, -2 * std::numbers::pi / static_cast<double>(len));
    for (std::size_t i = 0; i < n; i += len) {
      std::complex<double> wk = 1;
      for (std::size_t j = 0; j < len / 2; ++j, wk *= w) {
        const auto u = x[i + j], t = wk * x[i + j + len / 2];
        x[i + j] = u + t;
        x[i + j + len / 2] = u - t;
      }
    }
  }
}

// Power per range bin of channel v, summed over every chirp of every frame, after removing each
// chirp's mean. The Hann window matters on the real captures: without it, slow drifts within the
// chirp leak into bins 1..5 (on the IWR1443's RX3 bin 1 then beats the target by 0.1 dB).
std::vector<double> range_profile(const radar_cube& cube, int v, bool window = true) {
  const int n = cube.samples;
  std::vector<double> power(n, 0.0);
  std::vector<std::complex<double>> x(n);
  for (int f = 0; f < cube.frames; ++f) {
    for (int l = 0; l < cube.loops; ++l) {
      std::complex<double> mean = 0;
      for (int i = 0; i < n; ++i) mean += std::complex<double>(cube.at(f, l, v, i));
      mean /= n;
      for (int i = 0; i < n; ++i) {
        const double w = window ? 0.5 - 0.5 * std::cos(2 * std::numbers::pi * i / n) : 1.0;
        x[i] = (std::complex<double>(cube.at(f, l, v, i)) - mean) * w;
      }
      fft(x);
      for (int i = 0; i < n; ++i) power[i] += std::norm(x[i]);
    }
  }
  return power;
}

int strongest_bin(const std::vector<double>& power) {
  return static_cast<int>(std::max_element(power.begin() + 1, power.end()) - power.begin());
}

// Image rejection with the Hann window over every chirp and channel, as detect_layout defines it.
double image_rejection_db(const radar_cube& cube) {
  double pos = 0, neg = 0;
  for (int v = 0; v < cube.channels; ++v) {
    const auto p = range_profile(cube, v);
    const int n = cube.samples;
    for (int k = 1; k < n / 2; ++k) pos += p[k];
    for (int k = n / 2 + 1; k < n; ++k) neg += p[k];
  }
  return 10 * std::log10(pos / neg);
}

std::optional<std::vector<std::byte>> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return std::nullopt;
  std::vector<char> raw((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::vector<std::byte> out(raw.size());
  std::transform(raw.begin(), raw.end(), out.begin(), [](char c) { return std::byte(c); });
  return out;
}

std::optional<std::string> read_text(const std::string& path) {
  std::ifstream f(path);
  if (!f) return std::nullopt;
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

struct real_capture {
  radar_config cfg;
  std::vector<std::byte> bytes;
};

// Loads ../shared/data/real/<name>.bin with its .cfg; empty when the files are not there.
std::optional<real_capture> load_real(const std::string& bin, const std::string& cfg_name) {
  const std::string dir = std::string(LLMATERIAL_SHARED_DIR) + "/data/real/";
  auto bytes = read_bytes(dir + bin);
  auto text = read_text(dir + cfg_name);
  if (!bytes || !text) return std::nullopt;
  auto cfg = parse_radar_config(*text, cfg_name);
  EXPECT_TRUE(cfg) << cfg.error().message;
  if (!cfg) return std::nullopt;
  return real_capture{std::move(*cfg), std::move(*bytes)};
}

std::string describe(const layout_detection& d) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(2);
  for (const auto& h : d.hypotheses) {
    os << "  " << to_string(h.layout) << ": image rejection " << h.image_rejection_db
       << " dB, score " << h.score << "\n";
  }
  os << "  margin " << d.margin_db << " dB; " << d.verdict << "\n";
  return os.str();
}

}  // namespace

// --- layouts and round trips -------------------------------------------------------------

TEST(CaptureCodec, DefaultLayoutFollowsAdcbufCfg) {
  auto cfg = make_cfg(8, 4, 1, 2, /*q_first=*/true, /*interleaved=*/false);
  EXPECT_EQ(default_layout(cfg), (capture_layout{lane_layout::raw, iq_order::q_first, 2, false}));
  cfg.q_first = false;
  cfg.interleaved = true;
  EXPECT_EQ(default_layout(cfg), (capture_layout{lane_layout::raw, iq_order::i_first, 2, true}));
  EXPECT_EQ(to_string(capture_layout{}), "raw/i-first/2-lane/blocks");
  EXPECT_EQ(to_string(capture_layout{lane_layout::delaned, iq_order::q_first, 4, true}),
            "delaned/q-first/4-lane/interleaved");
}

TEST(CaptureCodec, RoundTripRawLanes) { round_trip_all(lane_layout::raw, false); }
TEST(CaptureCodec, RoundTripDelaned) { round_trip_all(lane_layout::delaned, false); }
TEST(CaptureCodec, RoundTripInterleavedRawLanes) { round_trip_all(lane_layout::raw, true); }
TEST(CaptureCodec, RoundTripInterleavedDelaned) { round_trip_all(lane_layout::delaned, true); }

// Bytes written with the formats.md §2.6 offsets (and the README's layout B) must land at
// cube.at(f, l, v = k·R + r, n).
TEST(CaptureCodec, ClosedFormIndexFormulas) {
  const int N = 8, R = 4, Nc = 3, L = 2, F = 2;
  const auto cfg = make_cfg(N, R, Nc, L);
  const std::size_t chirp_bytes = 4 * N * R, frame_bytes = chirp_bytes * Nc * L;
  // A distinct value per component so any misplacement shows.
  auto code = [](int f, int l, int k, int r, int n, int q) {
    return static_cast<std::int16_t>(((((f * 2 + l) * 3 + k) * 4 + r) * 8 + n) * 2 + q - 700);
  };
  struct variant {
    capture_layout layout;
    std::size_t (*offset)(std::size_t base_chirp, int r, int n, int q);
  };
  const variant variants[] = {
      // 2-lane raw: base + r·4N + 8·⌊n/2⌋ + 2·(n mod 2) + 4·q
      {{lane_layout::raw, iq_order::i_first, 2, false},
       [](std::size_t b, int r, int n, int q) {
         return b + r * 4 * N + 8 * (n / 2) + 2 * (n % 2) + 4 * q;
       }},
      // 2-lane de-laned: base + r·4N + 4·n + 2·q
      {{lane_layout::delaned, iq_order::q_first, 2, false},
       [](std::size_t b, int r, int n, int q) { return b + r * 4 * N + 4 * n + 2 * q; }},
      // 4-lane raw interleaved: base + 16·n + 8·q + 2·rx
      {{lane_layout::raw, iq_order::i_first, 4, true},
       [](std::size_t b, int r, int n, int q) { return b + 16 * n + 8 * q + 2 * r; }},
      // 4-lane de-laned interleaved: base + 16·n + 4·rx + 2·q
      {{lane_layout::delaned, iq_order::i_first, 4, true},
       [](std::size_t b, int r, int n, int q) { return b + 16 * n + 4 * r + 2 * q; }},
      // layout B: I_rx0 I_rx1 Q_rx0 Q_rx1 I_rx2 I_rx3 Q_rx2 Q_rx3 per time sample
      {{lane_layout::raw, iq_order::q_first, 2, true},
       [](std::size_t b, int r, int n, int q) {
         return b + 16 * n + 8 * (r / 2) + 4 * q + 2 * (r % 2);
       }},
  };
  for (const auto& var : variants) {
    SCOPED_TRACE(to_string(var.layout));
    std::vector<std::byte> bytes(F * frame_bytes);
    for (int f = 0; f < F; ++f)
      for (int l = 0; l < L; ++l)
        for (int k = 0; k < Nc; ++k)
          for (int r = 0; r < R; ++r)
            for (int n = 0; n < N; ++n)
              for (int q = 0; q < 2; ++q) {
                const std::size_t base = f * frame_bytes + (l * Nc + k) * chirp_bytes;
                put_i16(bytes, var.offset(base, r, n, q), code(f, l, k, r, n, q));
              }
    auto decoded = decode_capture(bytes, cfg, var.layout);
    ASSERT_TRUE(decoded) << decoded.error().message;
    const bool q_first = var.layout.iq == iq_order::q_first;
    int wrong = 0;
    for (int f = 0; f < F; ++f)
      for (int l = 0; l < L; ++l)
        for (int k = 0; k < Nc; ++k)
          for (int r = 0; r < R; ++r)
            for (int n = 0; n < N; ++n) {
              const float i = code(f, l, k, r, n, q_first ? 1 : 0);
              const float qv = code(f, l, k, r, n, q_first ? 0 : 1);
              wrong += decoded->cube.at(f, l, k * R + r, n) != cfloat(i, qv);
            }
    EXPECT_EQ(wrong, 0);
  }
  // A hand-picked spot: frame 1, loop 1, slot 2, RX 3, sample 5 of 2-lane raw, I first, lives
  // at byte 1·768 + (1·3 + 2)·128 + 3·32 + 8·2 + 2·1 = 1522 (I) and 1526 (Q).
  std::vector<std::byte> bytes(F * frame_bytes);
  put_i16(bytes, 1522, 1234);
  put_i16(bytes, 1526, -4321);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_TRUE(decoded);
  EXPECT_EQ(decoded->cube.at(1, 1, 2 * R + 3, 5), cfloat(1234, -4321));
}

// --- sizes, truncation and refused configs -------------------------------------------------

TEST(CaptureCodec, TruncatedMidChirpDropsPartialFrame) {
  const auto cfg = make_cfg(16, 2, 1, 4);  // 128-byte chirps, 512-byte frames
  const auto cube = random_cube(cfg, 4, 7);
  auto bytes = encode_capture(cube, cfg, capture_layout{});
  bytes.resize(3 * 512 + 2 * 128 + 10);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_TRUE(decoded) << decoded.error().message;
  const auto& rep = decoded->report;
  EXPECT_EQ(rep.frames, 3u);
  EXPECT_EQ(rep.bytes_in, bytes.size());
  EXPECT_EQ(rep.dropped_bytes, 2u * 128 + 10);
  EXPECT_EQ(rep.dropped_chirps, 2u);
  EXPECT_TRUE(rep.truncated_chirp);
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_NE(rep.warnings[0].find("capture ends 10 bytes into chirp 2 of frame 3"), std::string::npos)
      << rep.warnings[0];
  EXPECT_NE(rep.warnings[0].find("(2 complete chirps"), std::string::npos) << rep.warnings[0];
  EXPECT_NE(rep.warnings[0].find("dropped"), std::string::npos) << rep.warnings[0];
  ASSERT_EQ(decoded->cube.frames, 3);
  EXPECT_TRUE(std::equal(decoded->cube.data.begin(), decoded->cube.data.end(), cube.data.begin()));
}

TEST(CaptureCodec, TruncatedAtChirpBoundary) {
  const auto cfg = make_cfg(16, 2, 1, 4);
  const auto cube = random_cube(cfg, 2, 8);
  auto bytes = encode_capture(cube, cfg, capture_layout{});
  bytes.resize(512 + 3 * 128);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_TRUE(decoded) << decoded.error().message;
  EXPECT_EQ(decoded->report.frames, 1u);
  EXPECT_EQ(decoded->report.dropped_bytes, 384u);
  EXPECT_EQ(decoded->report.dropped_chirps, 3u);
  EXPECT_FALSE(decoded->report.truncated_chirp);
  ASSERT_EQ(decoded->report.warnings.size(), 1u);
  EXPECT_NE(decoded->report.warnings[0].find("ends after chirp 2 of frame 1"), std::string::npos)
      << decoded->report.warnings[0];
  EXPECT_NE(decoded->report.warnings[0].find("(3 complete chirps"), std::string::npos);
}

TEST(CaptureCodec, EmptyStreamIsAnError) {
  const auto cfg = make_cfg(16, 2, 1, 4);
  auto decoded = decode_capture({}, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  const auto& m = decoded.error().message;
  EXPECT_NE(m.find("test.cfg"), std::string::npos) << m;
  EXPECT_NE(m.find("empty (0 bytes)"), std::string::npos) << m;
  EXPECT_NE(m.find("512 bytes per frame"), std::string::npos) << m;
}

TEST(CaptureCodec, StreamShorterThanOneFrameNamesTheSizes) {
  const auto cfg = make_cfg(16, 2, 1, 4);
  std::vector<std::byte> bytes(500);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  const auto& m = decoded.error().message;
  EXPECT_NE(m.find("holds 500 bytes"), std::string::npos) << m;
  EXPECT_NE(m.find("512 bytes per frame"), std::string::npos) << m;
  EXPECT_NE(m.find("16 complex samples × 2 RX"), std::string::npos) << m;
  EXPECT_NE(m.find("4 loops"), std::string::npos) << m;
  auto detected = detect_layout(bytes, cfg);
  ASSERT_FALSE(detected);
  EXPECT_NE(detected.error().message.find("holds 500 bytes"), std::string::npos);
}

TEST(CaptureCodec, OddSamplesOnTwoLanesAreRefused) {
  const auto cfg = make_cfg(15, 2, 1, 4);
  std::vector<std::byte> bytes(cfg.derived.bytes_per_frame);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  EXPECT_NE(decoded.error().message.find("15 ADC samples"), std::string::npos)
      << decoded.error().message;
  EXPECT_NE(decoded.error().message.find("numAdcSamples in profileCfg"), std::string::npos);
  // De-laned pairs and interleaved samples do not group along time, so they decode.
  EXPECT_TRUE(decode_capture(bytes, cfg, capture_layout{lane_layout::delaned}));
  EXPECT_TRUE(decode_capture(bytes, cfg, capture_layout{lane_layout::raw, iq_order::i_first, 2, true}));
}

TEST(CaptureCodec, ThreeRxNeedInterleave) {
  const auto cfg = make_cfg(16, 3, 1, 4);
  std::vector<std::byte> bytes(cfg.derived.bytes_per_frame);
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  EXPECT_NE(decoded.error().message.find("3 RX"), std::string::npos) << decoded.error().message;
  EXPECT_NE(decoded.error().message.find("channelCfg"), std::string::npos);
  EXPECT_NE(decoded.error().message.find("ChanInterleave 0"), std::string::npos);
  EXPECT_FALSE(validate_layout(cfg, capture_layout{}));
  EXPECT_TRUE(validate_layout(cfg, capture_layout{lane_layout::raw, iq_order::i_first, 2, true}));
}

TEST(CaptureCodec, RealSamplesAndHsiHeaderAreRefused) {
  auto cfg = make_cfg(16, 2, 1, 4);
  std::vector<std::byte> bytes(cfg.derived.bytes_per_frame);
  cfg.derived.complex_samples = false;
  cfg.adcbuf_real = 1;
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  EXPECT_NE(decoded.error().message.find("real ADC samples"), std::string::npos);
  EXPECT_NE(decoded.error().message.find("adcbufCfg -1 0 1 1 1"), std::string::npos)
      << decoded.error().message;

  cfg.adcbuf_real = 0;
  cfg.adc_output_fmt = 0;
  decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_NE(decoded.error().message.find("adcCfg 2 1"), std::string::npos) << decoded.error().message;

  cfg = make_cfg(16, 2, 1, 4);
  cfg.lvds_header = true;
  decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_capture);
  EXPECT_NE(decoded.error().message.find("HSI header"), std::string::npos);
  EXPECT_NE(decoded.error().message.find("lvdsStreamCfg -1 0 1 0"), std::string::npos)
      << decoded.error().message;
  std::vector<cfloat> out(cfg.derived.bytes_per_frame / 4);
  EXPECT_FALSE(decode_frame(bytes, cfg, capture_layout{}, out));
  EXPECT_TRUE(encode_capture(radar_cube(1, 4, 2, 16), cfg, capture_layout{}).empty());
}

TEST(CaptureCodec, BadLaneCountIsAnArgumentError) {
  const auto cfg = make_cfg(16, 2, 1, 4);
  std::vector<std::byte> bytes(cfg.derived.bytes_per_frame);
  auto decoded = decode_capture(bytes, cfg, capture_layout{lane_layout::raw, iq_order::i_first, 3});
  ASSERT_FALSE(decoded);
  EXPECT_EQ(decoded.error().kind, error_kind::invalid_argument);
  EXPECT_NE(decoded.error().message.find("3 LVDS lanes"), std::string::npos);
}

TEST(CaptureCodec, DecodeFrameChecksSizes) {
  const auto cfg = make_cfg(16, 2, 1, 4);
  const auto cube = random_cube(cfg, 1, 3);
  const auto bytes = encode_capture(cube, cfg, capture_layout{});
  std::vector<cfloat> out(cube.frame_size());
  auto ok = decode_frame(bytes, cfg, capture_layout{}, out);
  ASSERT_TRUE(ok) << ok.error().message;
  EXPECT_TRUE(std::equal(out.begin(), out.end(), cube.data.begin()));
  auto short_in = decode_frame(std::span(bytes).first(100), cfg, capture_layout{}, out);
  ASSERT_FALSE(short_in);
  EXPECT_EQ(short_in.error().kind, error_kind::invalid_capture);
  EXPECT_NE(short_in.error().message.find("got 100 bytes"), std::string::npos);
  EXPECT_NE(short_in.error().message.find("512 bytes per frame"), std::string::npos);
  std::vector<cfloat> small(10);
  EXPECT_FALSE(decode_frame(bytes, cfg, capture_layout{}, small));
}

TEST(CaptureCodec, CountsClippedComponents) {
  const auto cfg = make_cfg(4, 1, 1, 1);
  radar_cube cube(1, 1, 1, 4);
  cube.data = {cfloat(40000.0f, -1.4f), cfloat(-32768.0f, 32767.0f), cfloat(1.4f, -2.6f),
               cfloat(-1e9f, 12.0f)};
  std::size_t clipped = 0;
  const auto bytes = encode_capture(cube, cfg, capture_layout{}, &clipped);
  EXPECT_EQ(clipped, 4u);  // 40000 and -1e9 saturate, -32768 and 32767 sit on the rails
  auto decoded = decode_capture(bytes, cfg, capture_layout{});
  ASSERT_TRUE(decoded);
  EXPECT_EQ(decoded->report.clipped_samples, 4u);
  EXPECT_EQ(decoded->report.total_components, 8u);
  const std::vector<cfloat> expected = {cfloat(32767, -1), cfloat(-32768, 32767), cfloat(1, -3),
                                        cfloat(-32768, 12)};
  EXPECT_EQ(decoded->cube.data, expected);
  std::vector<cfloat> frame(4);
  auto n = decode_frame(bytes, cfg, capture_layout{}, frame);
  ASSERT_TRUE(n);
  EXPECT_EQ(*n, 4u);
}

// --- framed records ------------------------------------------------------------------------

TEST(CaptureCodec, FramedRecordsLostAndSwappedPackets) {
  const auto cfg = make_cfg(64, 4, 1, 8);  // 1024-byte chirps, 8192-byte frames
  const auto cube = random_cube(cfg, 2, 11);
  const auto stream = encode_capture(cube, cfg, capture_layout{});
  ASSERT_EQ(stream.size(), 16384u);
  EXPECT_FALSE(looks_framed(stream));

  // 1456-byte packets, the last one short; packet index 3 lost, 5 and 6 arrive swapped.
  std::vector<std::vector<std::byte>> records;
  for (std::size_t at = 0, seq = 1; at < stream.size(); at += 1456, ++seq) {
    const std::size_t len = std::min<std::size_t>(1456, stream.size() - at);
    records.push_back(record(static_cast<std::uint32_t>(seq), at, std::span(stream).subspan(at, len)));
  }
  ASSERT_EQ(records.size(), 12u);
  std::swap(records[5], records[6]);
  records.erase(records.begin() + 3);
  std::vector<std::byte> framed;
  for (const auto& r : records) framed.insert(framed.end(), r.begin(), r.end());
  ASSERT_TRUE(looks_framed(framed));

  auto unframed = unframe_records(framed);
  ASSERT_TRUE(unframed) << unframed.error().message;
  EXPECT_EQ(unframed->packets, 11u);
  EXPECT_EQ(unframed->lost_bytes, 1456u);
  EXPECT_EQ(unframed->out_of_order, 1u);
  ASSERT_EQ(unframed->bytes.size(), stream.size());
  const std::size_t gap = 3 * 1456;
  for (std::size_t i = 0; i < stream.size(); ++i) {
    const bool in_gap = i >= gap && i < gap + 1456;
    ASSERT_EQ(unframed->bytes[i], in_gap ? std::byte{0} : stream[i]) << "byte " << i;
  }

  auto decoded = decode_capture(framed, cfg, capture_layout{});
  ASSERT_TRUE(decoded) << decoded.error().message;
  const auto& rep = decoded->report;
  EXPECT_TRUE(rep.framed_records);
  EXPECT_EQ(rep.packets, 11u);
  EXPECT_EQ(rep.lost_bytes, 1456u);
  EXPECT_EQ(rep.bytes_in, stream.size());
  EXPECT_EQ(rep.frames, 2u);
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_NE(rep.warnings[0].find("1456 bytes"), std::string::npos) << rep.warnings[0];
  EXPECT_NE(rep.warnings[0].find("zero-filled"), std::string::npos) << rep.warnings[0];
  // Samples outside the gap (4 bytes each on 2 lanes, gap aligned to 8-byte groups) are intact.
  std::size_t differ = 0, zero_in_gap = 0;
  for (std::size_t i = 0; i < cube.data.size(); ++i) {
    const bool in_gap = i * 4 >= gap && i * 4 < gap + 1456;
    if (in_gap) {
      zero_in_gap += decoded->cube.data[i] == cfloat(0, 0);
    } else {
      differ += decoded->cube.data[i] != cube.data[i];
    }
  }
  EXPECT_EQ(differ, 0u);
  EXPECT_EQ(zero_in_gap, 1456u / 4);
}

TEST(CaptureCodec, MalformedRecordNamesTheByteOffset) {
  std::vector<std::byte> payload(1456, std::byte{1});
  auto framed = record(1, 0, payload);
  auto bad = record(2, 1456, std::span(payload).first(100));
  bad[4] = std::byte{0};  // payload size 0
  bad[5] = std::byte{0};
  framed.insert(framed.end(), bad.begin(), bad.end());
  ASSERT_TRUE(looks_framed(framed));
  auto r = unframe_records(framed);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_capture);
  EXPECT_NE(r.error().message.find("byte offset 1470"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("payload of 0 bytes"), std::string::npos) << r.error().message;

  // Too large a size.
  framed = record(1, 0, payload);
  bad = record(2, 1456, payload);
  bad[4] = std::byte{0xd0};  // 2000 = 0x07d0
  bad[5] = std::byte{0x07};
  framed.insert(framed.end(), bad.begin(), bad.end());
  r = unframe_records(framed);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("byte offset 1470"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("2000"), std::string::npos);

  // A record that runs past the end of the file.
  framed = record(1, 0, payload);
  framed.resize(1000);
  r = unframe_records(framed);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("byte offset 0"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("only 986"), std::string::npos) << r.error().message;

  // decode_capture passes the error on.
  const auto cfg = make_cfg(16, 2, 1, 4);
  auto decoded = decode_capture(framed, cfg, capture_layout{});
  ASSERT_FALSE(decoded);
  EXPECT_NE(decoded.error().message.find("byte offset 0"), std::string::npos);

  // A byte_count far beyond the data would zero-fill gigabytes: refused.
  framed = record(1, 0, payload);
  auto far = record(2, std::uint64_t{1} << 40, payload);
  framed.insert(framed.end(), far.begin(), far.end());
  r = unframe_records(framed);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("byte offset 1470"), std::string::npos) << r.error().message;
}

TEST(CaptureCodec, CorruptByteCountIsBoundedByThePayload) {
  // 64 records of 1456 bytes (93 KiB); the 41st claims a byte_count 1 MiB further on. The stream
  // may zero-fill at most as much as the records carry (+ 64 KiB), so this is refused with the
  // record's offset instead of a 1 MiB stream (which a 16× bound used to accept: 63 MB → 2.95 GB).
  std::vector<std::byte> payload(1456, std::byte{3});
  std::vector<std::byte> framed;
  for (std::uint32_t i = 0; i < 64; ++i) {
    const std::uint64_t at = i == 40 ? (std::uint64_t{1} << 20) : std::uint64_t{i} * 1456;
    const auto r = record(i + 1, at, payload);
    framed.insert(framed.end(), r.begin(), r.end());
  }
  ASSERT_TRUE(looks_framed(framed));
  auto r = unframe_records(framed);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_capture);
  EXPECT_NE(r.error().message.find("byte offset " + std::to_string(40 * 1470)), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("corrupt"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("bounded"), std::string::npos) << r.error().message;

  // Within the bound (half the packets lost) the stream is still rebuilt, zero-filled.
  framed.clear();
  for (std::uint32_t i = 0; i < 64; i += 2) {
    const auto rec = record(i + 1, std::uint64_t{i} * 1456, payload);
    framed.insert(framed.end(), rec.begin(), rec.end());
  }
  r = unframe_records(framed);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(r->bytes.size(), 63u * 1456);
  EXPECT_EQ(r->lost_bytes, 31u * 1456);
}

// --- layout detection ------------------------------------------------------------------------

TEST(CaptureCodec, DetectLayoutOnSyntheticTones) {
  const int N = 128, R = 4, slots = 2, loops = 16;
  const auto cfg = make_cfg(N, R, slots, loops);
  radar_cube cube(2, loops, slots * R, N);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 30.0f);
  const double bins[] = {19.0, 37.4, 52.0};
  const double amps[] = {3000.0, 800.0, 400.0};
  for (int f = 0; f < cube.frames; ++f)
    for (int l = 0; l < loops; ++l)
      for (int v = 0; v < slots * R; ++v)
        for (int n = 0; n < N; ++n) {
          std::complex<double> x = 0;
          for (int t = 0; t < 3; ++t) {
            x += std::polar(amps[t], 2 * std::numbers::pi * bins[t] * n / N + 0.7 * v + 0.3 * t);
          }
          cube.at(f, l, v, n) = cfloat(static_cast<float>(x.real()) + noise(rng),
                                       static_cast<float>(x.imag()) + noise(rng));
        }
  // The ten distinct hypotheses with 4 RX (de-laned interleaved reads the same on 2 or 4 lanes).
  std::vector<capture_layout> candidates;
  for (iq_order iq : {iq_order::i_first, iq_order::q_first}) {
    candidates.push_back({lane_layout::raw, iq, 2, false});
    candidates.push_back({lane_layout::raw, iq, 2, true});
    candidates.push_back({lane_layout::raw, iq, 4, true});
    candidates.push_back({lane_layout::delaned, iq, 2, false});
    candidates.push_back({lane_layout::delaned, iq, 2, true});
  }
  for (const auto& layout : candidates) {
    SCOPED_TRACE(to_string(layout));
    const auto bytes = encode_capture(cube, cfg, layout);
    auto d = detect_layout(bytes, cfg);
    ASSERT_TRUE(d) << d.error().message;
      EXPECT_EQ(d->hypotheses.size(), 10u) << describe(*d);
    EXPECT_EQ(d->best(), layout) << describe(*d);
    EXPECT_TRUE(d->confident) << describe(*d);
    EXPECT_GT(d->hypotheses.front().image_rejection_db, 20.0) << describe(*d);
    EXPECT_NE(d->verdict.find(to_string(layout)), std::string::npos) << d->verdict;
  }
}

TEST(CaptureCodec, DetectLayoutIsNotConfidentWithoutSignal) {
  const auto cfg = make_cfg(64, 2, 1, 8);
  radar_cube cube(1, 8, 2, 64);
  std::mt19937 rng(9);
  std::normal_distribution<float> noise(0.0f, 100.0f);
  for (auto& x : cube.data) x = cfloat(noise(rng), noise(rng));
  auto d = detect_layout(encode_capture(cube, cfg, capture_layout{}), cfg);
  ASSERT_TRUE(d) << d.error().message;
  EXPECT_FALSE(d->confident) << describe(*d);
  EXPECT_NE(d->verdict.find("too close to trust"), std::string::npos) << d->verdict;
}

// --- real captures -------------------------------------------------------------------------

TEST(CaptureCodecReal, Awr16xxStaticEightFrames) {
  auto cap = load_real("uw_awr16xx_static_8frames.bin", "uw_awr16xx.cfg");
  if (!cap) GTEST_SKIP() << "real capture not found under " << LLMATERIAL_SHARED_DIR << "/data/real";
  const auto layout = default_layout(cap->cfg);
  ASSERT_EQ(layout, (capture_layout{lane_layout::raw, iq_order::i_first, 2, false}));
  auto decoded = decode_capture(cap->bytes, cap->cfg, layout);
  ASSERT_TRUE(decoded) << decoded.error().message;
  const auto& rep = decoded->report;
  const auto& cube = decoded->cube;
  EXPECT_EQ(rep.frames, 7u);
  EXPECT_EQ(rep.bytes_in, 4190862u);
  EXPECT_EQ(rep.dropped_bytes, 4190862u - 7u * 524288u);  // 520846
  EXPECT_EQ(rep.dropped_chirps, 127u);
  EXPECT_TRUE(rep.truncated_chirp);
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_NE(rep.warnings[0].find("654 bytes into chirp 127 of frame 7"), std::string::npos)
      << rep.warnings[0];
  EXPECT_NE(rep.warnings[0].find("3442 bytes short"), std::string::npos) << rep.warnings[0];
  EXPECT_FALSE(rep.framed_records);
  ASSERT_EQ(cube.frames, 7);
  ASSERT_EQ(cube.loops, 128);
  ASSERT_EQ(cube.channels, 4);
  ASSERT_EQ(cube.samples, 256);

  // RX0 and RX1 peak at bin 29. RX2 and RX3 start every chirp with a large low-frequency
  // transient (±2500 counts over the first ~30 samples on RX3) that outweighs the target even
  // with the window, so there the target only shows as a local maximum.
  for (int v = 0; v < 4; ++v) {
    const auto p = range_profile(cube, v);
    if (v < 2) {
      EXPECT_EQ(strongest_bin(p), 29) << "RX " << v;
    } else {
      EXPECT_LE(strongest_bin(p), 6) << "RX " << v;
    }
    EXPECT_TRUE(p[29] > p[28] && p[29] > p[30]) << "RX " << v;
  }
  const double rejection = image_rejection_db(cube);
  EXPECT_GT(rejection, 8.0);
  EXPECT_LT(rejection, 18.0);

  // The first chirp of each frame is a start-up transient: compare every chirp with the frame's
  // per-sample median chirp.
  for (int f = 0; f < cube.frames; ++f) {
    std::vector<double> distance(cube.loops, 0.0);
    std::vector<float> re(cube.loops), im(cube.loops);
    for (int v = 0; v < cube.channels; ++v) {
      for (int n = 0; n < cube.samples; ++n) {
        for (int l = 0; l < cube.loops; ++l) {
          re[l] = cube.at(f, l, v, n).real();
          im[l] = cube.at(f, l, v, n).imag();
        }
        auto mid = cube.loops / 2;
        std::nth_element(re.begin(), re.begin() + mid, re.end());
        std::nth_element(im.begin(), im.begin() + mid, im.end());
        const cfloat median(re[mid], im[mid]);
        for (int l = 0; l < cube.loops; ++l) distance[l] += std::abs(cube.at(f, l, v, n) - median);
      }
    }
    double others = 0;
    for (int l = 1; l < cube.loops; ++l) others = std::max(others, distance[l]);
    // Measured: about 150 counts per sample for chirp 0 against at most 14 for the others.
    EXPECT_GT(distance[0], 5.0 * others) << "frame " << f;
  }

  auto d = detect_layout(cap->bytes, cap->cfg);
  ASSERT_TRUE(d) << d.error().message;
  EXPECT_EQ(d->best(), layout) << describe(*d);
  EXPECT_TRUE(d->confident) << describe(*d);
  EXPECT_GT(d->margin_db, 15.0) << describe(*d);
  EXPECT_NEAR(d->hypotheses.front().image_rejection_db, 13.4, 1.0);
  // The Q-first reading is the mirror image.
  for (const auto& h : d->hypotheses) {
    if (h.layout == capture_layout{lane_layout::raw, iq_order::q_first, 2, false}) {
      EXPECT_NEAR(h.image_rejection_db, -d->hypotheses.front().image_rejection_db, 1e-6);
    }
  }
}

TEST(CaptureCodecReal, Iwr1443LayoutB) {
  auto cap = load_real("mmrobot_iwr1443_static_50frames.bin", "mmrobot_iwr1443.cfg");
  if (!cap) GTEST_SKIP() << "real capture not found under " << LLMATERIAL_SHARED_DIR << "/data/real";
  const capture_layout layout_b{lane_layout::raw, iq_order::i_first, 2, true};
  ASSERT_EQ(default_layout(cap->cfg), layout_b);
  auto decoded = decode_capture(cap->bytes, cap->cfg, layout_b);
  ASSERT_TRUE(decoded) << decoded.error().message;
  const auto& cube = decoded->cube;
  EXPECT_EQ(decoded->report.frames, 50u);
  EXPECT_EQ(decoded->report.dropped_bytes, 0u);
  EXPECT_TRUE(decoded->report.warnings.empty());
  ASSERT_EQ(cube.channels, 4);
  ASSERT_EQ(cube.samples, 256);
  for (int v = 0; v < 4; ++v) {
    const auto p = range_profile(cube, v);
    EXPECT_EQ(strongest_bin(p), 19) << "RX " << v;
    for (int near : {9, 26}) {
      bool local_max = false;
      for (int b = near - 1; b <= near + 1; ++b) local_max |= p[b] > p[b - 1] && p[b] > p[b + 1];
      EXPECT_TRUE(local_max) << "RX " << v << " near bin " << near;
    }
  }
  const double rejection = image_rejection_db(cube);
  EXPECT_GT(rejection, 20.0);

  auto d = detect_layout(cap->bytes, cap->cfg);
  ASSERT_TRUE(d) << d.error().message;
  EXPECT_EQ(d->best(), layout_b) << describe(*d);
  EXPECT_TRUE(d->confident) << describe(*d);
  // Every other lane pairing gives no preference for positive frequencies; B read Q first is
  // the conjugate and mirrors the rejection.
  auto conjugate_b = layout_b;
  conjugate_b.iq = iq_order::q_first;
  for (const auto& h : d->hypotheses) {
    if (h.layout == layout_b) {
      EXPECT_GT(h.image_rejection_db, 20.0);
    } else if (h.layout == conjugate_b) {
      EXPECT_LT(h.image_rejection_db, -20.0);
    } else {
      EXPECT_LT(std::abs(h.image_rejection_db), 5.0) << to_string(h.layout);
    }
  }
  EXPECT_GT(d->margin_db, 20.0) << describe(*d);
}
