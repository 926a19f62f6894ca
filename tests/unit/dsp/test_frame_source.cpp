// The streaming path (frame_source → process_capture, frame by frame) against the cube path
// (decode_capture → process): bit-identical measurements, background models and decode reports.
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <cstring>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/frame_source.hpp"
#include "llmaterial/dsp/target.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

std::optional<std::vector<std::byte>> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return std::nullopt;
  std::vector<char> c((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::vector<std::byte> b(c.size());
  std::memcpy(b.data(), c.data(), c.size());
  return b;
}

radar_config paper_cfg() {
  auto cfg = parse_radar_config(read_text(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg"), "paper.cfg");
  EXPECT_TRUE(cfg) << cfg.error().message;
  return *cfg;
}

// A static point target at `range_m` and `angle_deg` plus complex noise, in ADC counts; frames
// differ only by their noise, so most (not necessarily all) frames pick the same cell.
radar_cube scene(const radar_config& cfg, int frames, double range_m, double angle_deg, double amplitude,
                 double noise_std, unsigned seed) {
  const auto& d = cfg.derived;
  radar_cube cube(frames, d.num_loops, d.num_virtual, d.num_samples);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, noise_std);
  for (int f = 0; f < frames; ++f) {
    for (int l = 0; l < d.num_loops; ++l) {
      for (int v = 0; v < d.num_virtual; ++v) {
        const auto& ch = cfg.channels[static_cast<std::size_t>(v)];
        for (int n = 0; n < d.num_samples; ++n) {
          const double bin = range_m / d.range_bin_m;
          std::complex<double> x(g(rng), g(rng));
          x += std::polar(amplitude, 2 * pi * bin * n / d.num_samples -
                                         2 * pi * ch.x_m * std::sin(angle_deg * pi / 180) / d.wavelength_m);
          cube.at(f, l, v, n) = cfloat(x);
        }
      }
    }
  }
  return cube;
}

// Every field of two measurements, compared exactly (doubles with ==).
void expect_identical(const target_measurement& a, const target_measurement& b) {
  EXPECT_EQ(a.cell.range_bin, b.cell.range_bin);
  EXPECT_EQ(a.cell.doppler_bin, b.cell.doppler_bin);
  EXPECT_EQ(a.range_m, b.range_m);
  EXPECT_EQ(a.range_std_m, b.range_std_m);
  EXPECT_EQ(a.velocity_mps, b.velocity_mps);
  EXPECT_EQ(a.angle_deg, b.angle_deg);
  EXPECT_EQ(a.angle_std_deg, b.angle_std_deg);
  EXPECT_EQ(a.angle_capon_deg, b.angle_capon_deg);
  EXPECT_EQ(a.angle_bartlett_deg, b.angle_bartlett_deg);
  EXPECT_EQ(a.snr_linear, b.snr_linear);
  EXPECT_EQ(a.snr_std_db, b.snr_std_db);
  EXPECT_EQ(a.peak_power, b.peak_power);
  EXPECT_EQ(a.noise_power, b.noise_power);
  EXPECT_EQ(a.noise_cells, b.noise_cells);
  EXPECT_EQ(a.noise_fallback, b.noise_fallback);
  EXPECT_EQ(a.frames, b.frames);
  EXPECT_EQ(a.peak_adc_amplitude, b.peak_adc_amplitude);
  EXPECT_EQ(a.is_static, b.is_static);
  EXPECT_EQ(a.background_subtracted, b.background_subtracted);
  ASSERT_EQ(a.per_frame.size(), b.per_frame.size());
  for (std::size_t i = 0; i < a.per_frame.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(a.per_frame[i].range_bin_frac, b.per_frame[i].range_bin_frac);
    EXPECT_EQ(a.per_frame[i].angle_deg, b.per_frame[i].angle_deg);
    EXPECT_EQ(a.per_frame[i].peak_power, b.per_frame[i].peak_power);
    EXPECT_EQ(a.per_frame[i].noise_power, b.per_frame[i].noise_power);
  }
  ASSERT_EQ(a.detections.size(), b.detections.size());
  for (std::size_t i = 0; i < a.detections.size(); ++i) {
    EXPECT_EQ(a.detections[i].range_bin, b.detections[i].range_bin);
    EXPECT_EQ(a.detections[i].power, b.detections[i].power);
  }
}

// measure_target from the decoded cube and from the bytes frame by frame; the second also counts
// the clipped components the decode report counts.
void compare_paths(const std::vector<std::byte>& bytes, const radar_config& cfg, const capture_layout& layout,
                   const target_options& opt, const background_model* bg) {
  auto decoded = decode_capture(bytes, cfg, layout);
  ASSERT_TRUE(decoded) << decoded.error().message;
  auto cube_t = measure_target(decoded->cube, cfg, opt, bg);
  ASSERT_TRUE(cube_t) << cube_t.error().message;

  decode_report report;
  auto frames = describe_stream(bytes.size(), cfg, layout, report);
  ASSERT_TRUE(frames) << frames.error().message;
  EXPECT_EQ(*frames, decoded->report.frames);
  EXPECT_EQ(report.dropped_bytes, decoded->report.dropped_bytes);
  EXPECT_EQ(report.warnings, decoded->report.warnings);
  span_frame_source source(bytes, cfg.derived.bytes_per_frame);
  auto fp = frame_processor::create(cfg, opt.processing, bg);
  ASSERT_TRUE(fp) << fp.error().message;
  auto stream_t = measure_target(*fp, source, layout, opt.window, opt.measure);
  ASSERT_TRUE(stream_t) << stream_t.error().message;
  expect_identical(*cube_t, *stream_t);
  EXPECT_EQ(stream_t->clipped_components, decoded->report.clipped_samples);
}

}  // namespace

TEST(FrameSource, StreamingEqualsCubeOnSyntheticWithBackground) {
  const auto cfg = paper_cfg();
  const auto layout = default_layout(cfg);
  // Noise near the rails now and then, so the clipped count is not trivially zero.
  auto cube = scene(cfg, 6, 1.1, 12.0, 400.0, 40.0, 7);
  cube.at(2, 3, 1, 5) = cfloat(40000.0f, -40000.0f);
  cube.at(4, 0, 0, 0) = cfloat(-33000.0f, 10.0f);
  const auto bytes = encode_capture(cube, cfg, layout);
  ASSERT_FALSE(bytes.empty());
  const auto bg_bytes = encode_capture(scene(cfg, 3, 2.5, -20.0, 50.0, 40.0, 8), cfg, layout);

  // The background model both ways: bit-identical.
  auto bg_decoded = decode_capture(bg_bytes, cfg, layout);
  ASSERT_TRUE(bg_decoded);
  auto cube_model = build_background_model(bg_decoded->cube, cfg);
  ASSERT_TRUE(cube_model) << cube_model.error().message;
  span_frame_source bg_source(bg_bytes, cfg.derived.bytes_per_frame);
  auto stream_model = build_background_model(bg_source, cfg, layout);
  ASSERT_TRUE(stream_model) << stream_model.error().message;
  EXPECT_EQ(stream_model->chirps_averaged(), cube_model->chirps_averaged());
  ASSERT_EQ(stream_model->mean_windowed_chirp().size(), cube_model->mean_windowed_chirp().size());
  EXPECT_TRUE(std::equal(stream_model->mean_windowed_chirp().begin(), stream_model->mean_windowed_chirp().end(),
                         cube_model->mean_windowed_chirp().begin()));
  EXPECT_TRUE(std::equal(stream_model->mean_spectrum().begin(), stream_model->mean_spectrum().end(),
                         cube_model->mean_spectrum().begin()));

  target_options opt;
  compare_paths(bytes, cfg, layout, opt, &*cube_model);
  compare_paths(bytes, cfg, layout, opt, nullptr);
  opt.measure.angle_method = doa_method::bartlett;
  compare_paths(bytes, cfg, layout, opt, &*cube_model);
}

TEST(FrameSource, StreamingEqualsCubeWhenFramesDisagree) {
  // Two equal targets: frames pick either, so pass 2 must re-read the frames that lost the vote.
  const auto cfg = paper_cfg();
  const auto layout = default_layout(cfg);
  auto a = scene(cfg, 8, 1.0, 0.0, 60.0, 60.0, 11);
  const auto b = scene(cfg, 8, 1.8, 20.0, 60.0, 0.0, 12);
  for (std::size_t i = 0; i < a.data.size(); ++i) a.data[i] += b.data[i];
  const auto bytes = encode_capture(a, cfg, layout);
  auto decoded = decode_capture(bytes, cfg, layout);
  ASSERT_TRUE(decoded);
  auto t = measure_target(decoded->cube, cfg);
  ASSERT_TRUE(t) << t.error().message;
  compare_paths(bytes, cfg, layout, {}, nullptr);
}

TEST(FrameSource, TruncatedFinalFrameReportedAsDecodeCaptureDoes) {
  const auto cfg = paper_cfg();
  const auto layout = default_layout(cfg);
  auto bytes = encode_capture(scene(cfg, 3, 1.1, 0.0, 300.0, 30.0, 3), cfg, layout);
  bytes.resize(bytes.size() - cfg.derived.bytes_per_frame / 3 - 10);  // 2 frames and part of one, mid-chirp
  auto decoded = decode_capture(bytes, cfg, layout);
  ASSERT_TRUE(decoded);
  decode_report report;
  auto frames = describe_stream(bytes.size(), cfg, layout, report);
  ASSERT_TRUE(frames);
  EXPECT_EQ(*frames, 2u);
  EXPECT_EQ(report.frames, decoded->report.frames);
  EXPECT_EQ(report.bytes_in, decoded->report.bytes_in);
  EXPECT_EQ(report.dropped_bytes, decoded->report.dropped_bytes);
  EXPECT_EQ(report.dropped_chirps, decoded->report.dropped_chirps);
  EXPECT_EQ(report.truncated_chirp, decoded->report.truncated_chirp);
  EXPECT_TRUE(report.truncated_chirp);
  EXPECT_EQ(report.warnings, decoded->report.warnings);
  ASSERT_EQ(report.warnings.size(), 1u);
  compare_paths(bytes, cfg, layout, {}, nullptr);

  decode_report short_report;
  auto none = describe_stream(cfg.derived.bytes_per_frame - 1, cfg, layout, short_report);
  ASSERT_FALSE(none);
  EXPECT_EQ(none.error().kind, error_kind::invalid_capture);
  EXPECT_NE(none.error().message.find("less than one frame"), std::string::npos) << none.error().message;
}

TEST(FrameSource, FrameListChecksSizesAndIndices) {
  std::vector<std::byte> a(16), b(12);
  const std::span<const std::byte> frames[] = {a, b};
  frame_list_source src(frames, 16);
  EXPECT_EQ(src.frames(), 2u);
  ASSERT_TRUE(src.frame(0));
  auto wrong = src.frame(1);
  ASSERT_FALSE(wrong);
  EXPECT_EQ(wrong.error().kind, error_kind::invalid_capture);
  EXPECT_NE(wrong.error().message.find("12 bytes"), std::string::npos) << wrong.error().message;
  EXPECT_FALSE(src.frame(2));
  span_frame_source s(a, 5);  // 3 frames of 5 bytes, 1 byte left over
  EXPECT_EQ(s.frames(), 3u);
  ASSERT_TRUE(s.frame(2));
  EXPECT_EQ(s.frame(2)->data(), a.data() + 10);
  EXPECT_FALSE(s.frame(3));
}

TEST(FrameSource, EmptyBackgroundSourceIsRefused) {
  const auto cfg = paper_cfg();
  span_frame_source none(std::span<const std::byte>{}, cfg.derived.bytes_per_frame);
  auto m = build_background_model(none, cfg, default_layout(cfg));
  ASSERT_FALSE(m);
  EXPECT_EQ(m.error().kind, error_kind::invalid_argument);
}

TEST(FrameSourceReal, StreamingEqualsCubeOnRealCaptures) {
  const std::string real = std::string(LLMATERIAL_SHARED_DIR) + "/data/real/";
  struct real_case {
    const char* bin;
    const char* cfg;
    double min_range_m;
  };
  int ran = 0;
  for (const auto& c : {real_case{"uw_awr16xx_static_8frames.bin", "uw_awr16xx.cfg", 0.5},
                        real_case{"mmrobot_iwr1443_static_50frames.bin", "mmrobot_iwr1443.cfg", 0.2}}) {
    SCOPED_TRACE(c.bin);
    auto bytes = read_bytes(real + c.bin);
    if (!bytes) continue;
    auto cfg = parse_radar_config(read_text(real + c.cfg), c.cfg);
    ASSERT_TRUE(cfg) << cfg.error().message;
    target_options opt;
    opt.window.min_range_m = c.min_range_m;
    // The AWR16xx capture is per-RX blocks (fused decode); the IWR1443 one channel-interleaved.
    compare_paths(*bytes, *cfg, default_layout(*cfg), opt, nullptr);
    // Its own first frames as a background: the model both ways, then measured with it.
    auto decoded = decode_capture(*bytes, *cfg, default_layout(*cfg));
    ASSERT_TRUE(decoded);
    radar_cube first(2, decoded->cube.loops, decoded->cube.channels, decoded->cube.samples);
    std::copy_n(decoded->cube.data.begin(), first.data.size(), first.data.begin());
    auto cube_model = build_background_model(first, *cfg);
    ASSERT_TRUE(cube_model);
    span_frame_source src{std::span<const std::byte>(*bytes).first(2 * cfg->derived.bytes_per_frame), cfg->derived.bytes_per_frame};
    auto stream_model = build_background_model(src, *cfg, default_layout(*cfg));
    ASSERT_TRUE(stream_model);
    EXPECT_TRUE(std::equal(stream_model->mean_spectrum().begin(), stream_model->mean_spectrum().end(),
                           cube_model->mean_spectrum().begin()));
    ++ran;
  }
  if (ran == 0) GTEST_SKIP() << "real captures not found under " << real;
}
