#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <complex>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <new>
#include <random>
#include <sstream>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/radar_config.hpp"

using namespace llmaterial::dsp;

// Counting global operator new for FrameProcessor.PerFrameCallsDoNotAllocate. Counting is off
// except inside that test, so every other test in the binary is unaffected. GCC cannot see that
// the replaced new and delete pair malloc with free, hence the pragma.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
namespace {
std::atomic<bool> g_count_allocs{false};
std::atomic<long> g_allocs{0};
}  // namespace
void* operator new(std::size_t n) {
  if (g_count_allocs.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace {

constexpr double pi = 3.14159265358979323846;

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

radar_config paper_cfg() {
  auto cfg = parse_radar_config(read_text(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg"), "paper.cfg");
  EXPECT_TRUE(cfg) << cfg.error().message;
  return *cfg;
}

struct tone {
  double range_bin = 0;
  double velocity_mps = 0;
  double angle_deg = 0;
  double amplitude = 1;
  double phase = 0;
};

// Adds point scatterers to every frame per the IF model (conventions.md §2): beat tone at the
// range bin, Doppler phase 4π·v·t/λ at each chirp's own time (loop·T_r + slot·Tc), angle phase
// −2π·x_v·sinθ/λ; plus complex Gaussian noise of variance noise_var.
void synthesize(radar_cube& cube, const radar_config& cfg, const std::vector<tone>& tones, double noise_var,
                unsigned seed) {
  const auto& d = cfg.derived;
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, std::sqrt(noise_var / 2));
  for (int f = 0; f < cube.frames; ++f) {
    for (int l = 0; l < cube.loops; ++l) {
      for (int v = 0; v < cube.channels; ++v) {
        const auto& ch = cfg.channels[static_cast<std::size_t>(v)];
        const double t = (f * cube.loops + l) * d.loop_period_s + ch.slot * d.chirp_period_s;
        for (int n = 0; n < cube.samples; ++n) {
          std::complex<double> x = 0;
          for (const auto& s : tones) {
            const double ph = 2 * pi * s.range_bin * n / cube.samples + 4 * pi * s.velocity_mps * t / d.wavelength_m -
                              2 * pi * ch.x_m * std::sin(s.angle_deg * pi / 180) / d.wavelength_m + s.phase;
            x += std::polar(s.amplitude, ph);
          }
          if (noise_var > 0) x += std::complex<double>(g(rng), g(rng));
          cube.at(f, l, v, n) = cfloat(x);
        }
      }
    }
  }
}

radar_cube make_cube(const radar_config& cfg, int frames) {
  return radar_cube(frames, cfg.derived.num_loops, cfg.derived.num_virtual, cfg.derived.num_samples);
}

frame_processor make_processor(const radar_config& cfg, const processing_options& o = {},
                               const background_model* bg = nullptr) {
  auto fp = frame_processor::create(cfg, o, bg);
  EXPECT_TRUE(fp) << fp.error().message;
  return std::move(*fp);
}

// Expected processed power of a unit-amplitude on-bin tone: V·(Σw_r·Σw_d)².
double tone_power(const frame_processor& fp, double amplitude) {
  const auto rg = fp.range_window_gains(), dg = fp.doppler_window_gains();
  return fp.num_channels() * std::pow(amplitude * rg.coherent * dg.coherent, 2);
}

double db(double x) { return 10 * std::log10(x); }

}  // namespace

TEST(RangeFft, PeakLandsInBeatBin) {
  const auto cfg = paper_cfg();
  auto cube = make_cube(cfg, 1);
  synthesize(cube, cfg, {{40, 0, 0, 1.0}}, 0.0, 1);
  auto fp = make_processor(cfg);
  ASSERT_TRUE(fp.process(cube.frame(0)));
  const auto& rd = fp.rd_map();
  int bk = 0, bd = 0;
  for (int k = 0; k < rd.rows; ++k)
    for (int d = 0; d < rd.cols; ++d)
      if (rd(k, d) > rd(bk, bd)) bk = k, bd = d;
  EXPECT_EQ(bk, 40);
  EXPECT_EQ(bd, fp.zero_doppler_bin());
  EXPECT_EQ(fp.zero_doppler_bin(), 16);
  // On-bin power is exactly the window gains (non-coherent sum over the 12 virtual channels).
  EXPECT_NEAR(db(rd(40, 16)), db(tone_power(fp, 1.0)), 0.01);
  EXPECT_NEAR(fp.range_axis_m()[40], 40 * cfg.derived.range_bin_m, 1e-12);
}

TEST(RangeFft, FractionalToneRefinedWithoutScalloping) {
  const auto cfg = paper_cfg();
  auto fp = make_processor(cfg);
  for (double k0 : {40.37, 63.5, 17.81}) {
    auto cube = make_cube(cfg, 1);
    synthesize(cube, cfg, {{k0, 0, 0, 1.0}}, 0.0, 2);
    ASSERT_TRUE(fp.process(cube.frame(0)));
    ASSERT_FALSE(fp.detections().empty());
    const auto m = fp.measure({static_cast<int>(std::lround(k0)), fp.zero_doppler_bin()});
    EXPECT_NEAR(m.range_bin_frac, k0, 0.02) << k0;
    EXPECT_NEAR(m.range_m, k0 * cfg.derived.range_bin_m, 0.02 * cfg.derived.range_bin_m);
    // The refined peak power equals the on-bin power: no scalloping loss (Hann would lose 1.4 dB
    // at half a bin).
    EXPECT_NEAR(db(m.peak_power), db(tone_power(fp, 1.0)), 0.05) << k0;
    EXPECT_TRUE(m.is_static);
    EXPECT_EQ(m.velocity_mps, 0.0);
  }
}

TEST(RangeFft, FractionalToneWithNoiseWithinTwoHundredthsOfABin) {
  const auto cfg = paper_cfg();
  auto fp = make_processor(cfg);
  auto cube = make_cube(cfg, 4);
  synthesize(cube, cfg, {{52.23, 0, 10, 0.5}}, 1.0, 3);  // −6 dB per sample, ~30 dB processed
  for (int f = 0; f < cube.frames; ++f) {
    ASSERT_TRUE(fp.process(cube.frame(f)));
    const auto m = fp.measure({52, fp.zero_doppler_bin()});
    EXPECT_NEAR(m.range_bin_frac, 52.23, 0.02);
    EXPECT_NEAR(db(m.peak_power), db(tone_power(fp, 0.5)), 0.3);
  }
}

TEST(Doppler, MovingTargetLandsInSignedBin) {
  const auto cfg = paper_cfg();
  const double dv = cfg.derived.velocity_resolution_mps;
  auto fp = make_processor(cfg);
  for (int bins : {4, -4, 7}) {
    auto cube = make_cube(cfg, 1);
    synthesize(cube, cfg, {{60, bins * dv, 0, 1.0}}, 0.0, 4);
    ASSERT_TRUE(fp.process(cube.frame(0)));
    const auto& rd = fp.rd_map();
    int bd = 0;
    for (int d = 0; d < rd.cols; ++d)
      if (rd(60, d) > rd(60, bd)) bd = d;
    // Receding (positive velocity) lands above zero Doppler.
    EXPECT_EQ(bd, fp.zero_doppler_bin() + bins) << bins;
    EXPECT_NEAR(fp.velocity_axis_mps()[static_cast<std::size_t>(bd)], bins * dv, 1e-9);
    const auto m = fp.measure({60, bd});
    EXPECT_FALSE(m.is_static);
    EXPECT_NEAR(m.velocity_mps, bins * dv, 0.02);
  }
  // Off-bin velocity: parabolic interpolation gets within a tenth of a bin.
  auto cube = make_cube(cfg, 1);
  synthesize(cube, cfg, {{60, -2.3 * dv, 0, 1.0}}, 0.0, 5);
  ASSERT_TRUE(fp.process(cube.frame(0)));
  const auto m = fp.measure({60, fp.zero_doppler_bin() - 2});
  EXPECT_NEAR(m.velocity_mps, -2.3 * dv, 0.1 * dv);
}

TEST(Doppler, TdmCompensationRestoresAngleOfMovingTarget) {
  const auto cfg = paper_cfg();
  const double v = 10 * cfg.derived.velocity_resolution_mps;  // 3.8 m/s, on a Doppler bin
  auto cube = make_cube(cfg, 1);
  synthesize(cube, cfg, {{70, v, 20.0, 1.0}}, 0.01, 6);
  processing_options on, off;
  off.tdm_compensation = false;
  auto fp_on = make_processor(cfg, on);
  auto fp_off = make_processor(cfg, off);
  ASSERT_TRUE(fp_on.process(cube.frame(0)));
  ASSERT_TRUE(fp_off.process(cube.frame(0)));
  const target_cell cell{70, fp_on.zero_doppler_bin() + 10};
  const auto a = fp_on.measure(cell);
  const auto b = fp_off.measure(cell);
  ASSERT_TRUE(a.angle_valid);
  EXPECT_NEAR(a.angle_capon_deg, 20.0, 0.1);
  EXPECT_NEAR(a.angle_bartlett_deg, 20.0, 0.1);
  // Without compensation the second TX's half of the ULA carries 2π·f_D·Tc = 0.65 rad of extra
  // phase: a bias of several degrees.
  EXPECT_GT(std::fabs(b.angle_bartlett_deg - 20.0), 1.5);
  EXPECT_GT(std::fabs(b.angle_capon_deg - 20.0), 1.5);
  // Detection angles (FFT) get the same compensation.
  ASSERT_FALSE(fp_on.detections().empty());
  bool found = false;
  for (const auto& d : fp_on.detections()) {
    if (d.range_bin == 70 && d.doppler_bin == cell.doppler_bin) {
      found = true;
      EXPECT_NEAR(d.angle_deg, 20.0, 1.0);
      EXPECT_NEAR(d.velocity_mps, v, 1e-9);
    }
  }
  EXPECT_TRUE(found);
}

TEST(Background, RemovesStaticClutterBy40dBAndKeepsTarget) {
  const auto cfg = paper_cfg();
  const std::vector<tone> clutter{{30.4, 0, -15, 50.0, 0.3}};
  auto bg_cube = make_cube(cfg, 8);
  synthesize(bg_cube, cfg, clutter, 1.0, 7);
  auto scene = make_cube(cfg, 2);
  auto with_target = clutter;
  with_target.push_back({45.0, 0, 12, 2.0, 1.1});  // 4.0 m, inside the default window
  synthesize(scene, cfg, with_target, 1.0, 8);

  auto bg = build_background_model(bg_cube, cfg);
  ASSERT_TRUE(bg) << bg.error().message;
  EXPECT_EQ(bg->chirps_averaged(), 8 * 32);
  auto raw = make_processor(cfg);
  auto sub = make_processor(cfg, {}, &*bg);
  EXPECT_TRUE(sub.has_background());
  ASSERT_TRUE(raw.process(scene.frame(1)));
  ASSERT_TRUE(sub.process(scene.frame(1)));
  const int zd = raw.zero_doppler_bin();
  const double before = raw.rd_map()(30, zd), after = sub.rd_map()(30, zd);
  EXPECT_GT(db(before) - db(after), 40.0);
  // The target, present only in the scene, keeps its power.
  EXPECT_NEAR(db(sub.rd_map()(45, zd)), db(raw.rd_map()(45, zd)), 0.5);
  // ... and is what the search window finds; without the background the clutter wins.
  auto t_sub = sub.select_target({});
  auto t_raw = raw.select_target({});
  ASSERT_TRUE(t_sub) << t_sub.error().message;
  ASSERT_TRUE(t_raw) << t_raw.error().message;
  EXPECT_EQ(t_sub->range_bin, 45);
  EXPECT_EQ(t_raw->range_bin, 30);
  // Sub-bin refinement subtracts the background at the fractional bin too.
  const auto m = sub.measure(*t_sub);
  EXPECT_NEAR(m.range_bin_frac, 45.0, 0.05);
  EXPECT_NEAR(m.angle_capon_deg, 12.0, 0.5);
}

TEST(Background, DimensionOrWindowMismatchIsAnError) {
  const auto cfg = paper_cfg();
  radar_cube wrong(2, 32, 8, 256);
  auto bg = build_background_model(wrong, cfg);
  ASSERT_FALSE(bg);
  EXPECT_EQ(bg.error().kind, error_kind::mismatch);
  EXPECT_NE(bg.error().message.find("8 channels"), std::string::npos) << bg.error().message;

  auto ok_cube = make_cube(cfg, 1);
  auto hamming_bg = build_background_model(ok_cube, cfg, window_kind::hamming);
  ASSERT_TRUE(hamming_bg);
  auto fp = frame_processor::create(cfg, {}, &*hamming_bg);
  ASSERT_FALSE(fp);
  EXPECT_EQ(fp.error().kind, error_kind::mismatch);
}

TEST(FrameProcessor, WrongFrameSizeIsAnError) {
  const auto cfg = paper_cfg();
  auto fp = make_processor(cfg);
  std::vector<cfloat> short_frame(100);
  auto r = fp.process(short_frame);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_argument);
}

TEST(FrameProcessor, RaMapPeaksAtTargetAngleWithPositiveSign) {
  const auto cfg = paper_cfg();
  auto cube = make_cube(cfg, 1);
  synthesize(cube, cfg, {{45, 0, 20.0, 1.0}, {90, 0, -30.0, 1.0}}, 0.01, 9);
  for (bool capon : {false, true}) {
    processing_options o;
    o.capon_ra_map = capon;
    auto fp = make_processor(cfg, o);
    ASSERT_TRUE(fp.process(cube.frame(0)));
    fp.compute_ra_map();
    const auto& ra = fp.ra_map();
    const auto ang = fp.angle_axis_deg();
    ASSERT_EQ(static_cast<std::size_t>(ra.cols), ang.size());
    ASSERT_EQ(ra.rows, 256);
    // Columns run from −90° to +90°, monotonically.
    for (std::size_t c = 1; c < ang.size(); ++c) EXPECT_GT(ang[c], ang[c - 1]);
    for (auto [k, truth] : {std::pair{45, 20.0}, std::pair{90, -30.0}}) {
      int bc = 0;
      for (int c = 0; c < ra.cols; ++c)
        if (ra(k, c) > ra(k, bc)) bc = c;
      EXPECT_NEAR(ang[static_cast<std::size_t>(bc)], truth, 2.5) << "capon=" << capon;
    }
    if (!capon) {
      // Bartlett normalisation |aᴴx|²/n²: an on-grid unit tone reads (Σw_r·Σw_d)² per element.
      const auto rg = fp.range_window_gains(), dg = fp.doppler_window_gains();
      int bc = 0;
      for (int c = 0; c < ra.cols; ++c)
        if (ra(45, c) > ra(45, bc)) bc = c;
      EXPECT_NEAR(db(ra(45, bc)), db(std::pow(rg.coherent * dg.coherent, 2)), 1.0);
    }
  }
}

TEST(Snr, MatchesAnalyticProcessedSnr) {
  const auto cfg = paper_cfg();
  const double a = 0.5, noise_var = 2.0;  // −9 dB per sample
  auto cube = make_cube(cfg, 6);
  synthesize(cube, cfg, {{50, 0, 0, a}}, noise_var, 10);
  auto fp = make_processor(cfg);
  const auto rg = fp.range_window_gains(), dg = fp.doppler_window_gains();
  // SNR after the windowed range and Doppler FFTs (the channel sum scales peak and noise alike).
  const double analytic = a * a * std::pow(rg.coherent * dg.coherent, 2) / (noise_var * rg.noise_power * dg.noise_power);
  const double noise_analytic = fp.num_channels() * noise_var * rg.noise_power * dg.noise_power;
  double snr_sum = 0;
  for (int f = 0; f < cube.frames; ++f) {
    ASSERT_TRUE(fp.process(cube.frame(f)));
    const auto m = fp.measure({50, fp.zero_doppler_bin()});
    EXPECT_FALSE(m.noise_fallback);
    EXPECT_GT(m.noise_cells, 5000);
    EXPECT_NEAR(db(m.noise_power), db(noise_analytic), 0.2);
    snr_sum += m.snr_linear;
  }
  EXPECT_NEAR(db(snr_sum / cube.frames), db(analytic), 0.5) << "analytic " << db(analytic) << " dB";
}

TEST(FrameProcessor, PerFrameCallsDoNotAllocate) {
  const auto cfg = paper_cfg();
  auto cube = make_cube(cfg, 2);
  synthesize(cube, cfg, {{40.3, 0, 10, 1.0}, {80, 1.2, -20, 0.5}}, 0.5, 11);
  auto bg_cube = make_cube(cfg, 1);
  synthesize(bg_cube, cfg, {}, 0.5, 12);
  auto bg = build_background_model(bg_cube, cfg);
  ASSERT_TRUE(bg);
  for (bool capon_ra : {false, true}) {
    processing_options o;
    o.capon_ra_map = capon_ra;
    auto fp = make_processor(cfg, o, &*bg);
    ASSERT_TRUE(fp.process(cube.frame(0)));  // warm-up outside the counted region
    const target_window win;
    g_allocs = 0;
    g_count_allocs = true;
    bool ok = true;
    for (int f = 0; f < 2; ++f) {
      ok = ok && fp.process(cube.frame(f)).has_value();
      auto cell = fp.select_target(win);
      ok = ok && cell.has_value();
      if (cell) (void)fp.measure(*cell);
      fp.compute_ra_map();
    }
    g_count_allocs = false;
    EXPECT_TRUE(ok);
    EXPECT_EQ(g_allocs.load(), 0) << "capon_ra=" << capon_ra;
  }
}

TEST(FrameProcessor, DetectionsCarryPhysicalCoordinates) {
  const auto cfg = paper_cfg();
  auto cube = make_cube(cfg, 1);
  const double dv = cfg.derived.velocity_resolution_mps;
  synthesize(cube, cfg, {{33, 0, -25, 1.0}, {120, -3 * dv, 35, 1.0}}, 0.01, 13);
  auto fp = make_processor(cfg);
  ASSERT_TRUE(fp.process(cube.frame(0)));
  int hits = 0;
  for (const auto& d : fp.detections()) {
    if (d.range_bin == 33 && d.doppler_bin == 16) {
      ++hits;
      EXPECT_NEAR(d.angle_deg, -25, 1.0);
      EXPECT_EQ(d.velocity_mps, 0.0);
    }
    if (d.range_bin == 120 && d.doppler_bin == 13) {
      ++hits;
      EXPECT_NEAR(d.angle_deg, 35, 1.5);
      EXPECT_NEAR(d.velocity_mps, -3 * dv, 1e-9);
      EXPECT_NEAR(d.range_m, 120 * cfg.derived.range_bin_m, 1e-9);
    }
    EXPECT_GT(d.power, d.threshold);
  }
  EXPECT_EQ(hits, 2);
}

TEST(FrameProcessor, WindowsAndProcessingId) {
  EXPECT_EQ(window_from_string("blackman-harris"), window_kind::blackman_harris);
  EXPECT_FALSE(window_from_string("kaiser"));
  // Periodic (DFT-even) Hann: w[i] = 0.5 − 0.5·cos(2πi/n); Σw = n/2, Σw² = 3n/8.
  const auto w = make_window(window_kind::hann, 5);
  EXPECT_FLOAT_EQ(w[0], 0.0f);
  EXPECT_NEAR(w[1], 0.3454915f, 1e-6);
  EXPECT_NEAR(w[2], 0.9045085f, 1e-6);
  EXPECT_FLOAT_EQ(w[2], w[3]);
  const auto g = gains_of(w);
  EXPECT_NEAR(g.coherent, 2.5, 1e-6);
  EXPECT_NEAR(g.noise_power, 1.875, 1e-6);
  processing_options o;
  o.range_window = window_kind::blackman_harris;
  EXPECT_NE(processing_id(o).find("blackman-harris"), std::string::npos);
  // Every window keeps the fractional-bin peak power (the DTFT refinement does not depend on it).
  const auto cfg = paper_cfg();
  for (auto k : {window_kind::rectangular, window_kind::hamming, window_kind::blackman_harris}) {
    processing_options oo;
    oo.range_window = k;
    auto fp = make_processor(cfg, oo);
    auto cube = make_cube(cfg, 1);
    synthesize(cube, cfg, {{70.42, 0, 0, 1.0}}, 0.0, 14);
    ASSERT_TRUE(fp.process(cube.frame(0)));
    const auto m = fp.measure({70, fp.zero_doppler_bin()});
    EXPECT_NEAR(m.range_bin_frac, 70.42, 0.02) << to_string(k);
    EXPECT_NEAR(db(m.peak_power), db(tone_power(fp, 1.0)), 0.05) << to_string(k);
  }
}

TEST(FrameProcessor, RealAwr16xxCaptureStrongestRangeBin) {
  // ../shared/data/real/README.md: strongest range bin 29 (256-point FFT) on every RX; frame 0's
  // first chirp is a start-up transient, so frame 1 is used.
  const std::string dir = std::string(LLMATERIAL_SHARED_DIR) + "/data/real/";
  std::ifstream f(dir + "uw_awr16xx_static_8frames.bin", std::ios::binary);
  if (!f) GTEST_SKIP() << "real capture not available in " << dir;
  std::vector<char> raw((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  auto cfg = parse_radar_config(read_text(dir + "uw_awr16xx.cfg"), "uw_awr16xx.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  capture_layout layout;
  layout.iq = iq_order::i_first;
  auto cap = decode_capture(std::as_bytes(std::span(raw.data(), raw.size())), *cfg, layout);
  ASSERT_TRUE(cap) << cap.error().message;
  ASSERT_GE(cap->cube.frames, 2);
  auto fp = make_processor(*cfg);
  ASSERT_TRUE(fp.process(cap->cube.frame(1)));
  const auto& rd = fp.rd_map();
  const int zd = fp.zero_doppler_bin();
  int best = 1;
  for (int k = 1; k < rd.rows; ++k)  // bin 0 holds the DC/leakage of the IF chain
    if (rd(k, zd) > rd(best, zd)) best = k;
  EXPECT_EQ(best, 29);
  fp.compute_ra_map();
  EXPECT_EQ(fp.ra_map().rows, 256);
}

TEST(FrameProcessor, PeriodicHannConfinesAConstantToThreeBins) {
  // Why the windows are DFT-even: a static target (constant across loops) must not leak into the
  // Doppler cells the noise floor is estimated from.
  const int l = 32;
  const auto w = make_window(window_kind::hann, l);
  for (int m = 2; m <= l / 2; ++m) {
    std::complex<double> acc = 0;
    for (int i = 0; i < l; ++i) acc += static_cast<double>(w[i]) * std::polar(1.0, -2.0 * 3.14159265358979323846 * m * i / l);
    EXPECT_LT(std::abs(acc), 1e-5) << "bin " << m;
  }
}
