#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <fstream>
#include <random>
#include <sstream>
#include <vector>

#include "llmaterial/dsp/target.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;

std::string paper_text() {
  std::ifstream f(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg");
  std::ostringstream os;
  os << f.rdbuf();
  return os.str();
}

std::string replace_line(std::string text, const std::string& command, const std::string& line) {
  const auto p = text.find("\n" + command + " ");
  EXPECT_NE(p, std::string::npos) << command;
  const auto e = text.find('\n', p + 1);
  return text.replace(p + 1, e - p - 1, line);
}

radar_config parse(const std::string& text) {
  auto cfg = parse_radar_config(text, "test.cfg");
  EXPECT_TRUE(cfg) << cfg.error().message;
  return *cfg;
}

struct point {
  double range_m = 1;
  double velocity_mps = 0;
  double angle_deg = 0;
  double amplitude = 1;
  double phase = 0;
};

// IF model of conventions.md §2 for point targets (range as a fractional bin of cfg's range
// bin), plus complex Gaussian noise of variance noise_var.
radar_cube synthesize(const radar_config& cfg, int frames, const std::vector<point>& pts, double noise_var, unsigned seed) {
  const auto& d = cfg.derived;
  radar_cube cube(frames, d.num_loops, d.num_virtual, d.num_samples);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, std::sqrt(noise_var / 2));
  for (int f = 0; f < frames; ++f) {
    for (int l = 0; l < d.num_loops; ++l) {
      for (int v = 0; v < d.num_virtual; ++v) {
        const auto& ch = cfg.channels[static_cast<std::size_t>(v)];
        const double t = (f * d.num_loops + l) * d.loop_period_s + ch.slot * d.chirp_period_s;
        for (int n = 0; n < d.num_samples; ++n) {
          std::complex<double> x(g(rng), g(rng));
          for (const auto& p : pts) {
            const double bin = p.range_m / d.range_bin_m;
            x += std::polar(p.amplitude, 2 * pi * bin * n / d.num_samples + 4 * pi * p.velocity_mps * t / d.wavelength_m -
                                             2 * pi * ch.x_m * std::sin(p.angle_deg * pi / 180) / d.wavelength_m + p.phase);
          }
          cube.at(f, l, v, n) = cfloat(x);
        }
      }
    }
  }
  return cube;
}

}  // namespace

TEST(Target, RangeWithinOneCentimetreAndAggregates) {
  const auto cfg = parse(paper_text());
  const double truth = 1.2345;  // 13.9 bins: between bins
  const auto cube = synthesize(cfg, 5, {{truth, 0, 8.0, 0.3}}, 1.0, 41);
  auto t = measure_target(cube, cfg);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_NEAR(t->range_m, truth, 0.01);
  EXPECT_NEAR(t->range_m, truth, 0.003);  // in practice much better than the 1 cm target
  EXPECT_NEAR(t->angle_deg, 8.0, 0.5);
  EXPECT_NEAR(t->angle_bartlett_deg, 8.0, 0.5);
  EXPECT_EQ(t->angle_method, doa_method::capon);
  EXPECT_TRUE(t->is_static);
  EXPECT_EQ(t->velocity_mps, 0.0);
  EXPECT_EQ(t->frames, 5);
  ASSERT_EQ(t->per_frame.size(), 5u);
  EXPECT_EQ(t->num_samples, 256);
  EXPECT_EQ(t->num_loops, 32);
  EXPECT_EQ(t->num_channels, 12);
  EXPECT_EQ(t->integrated_samples, 256 * 32);
  EXPECT_EQ(t->azimuth_elements, 8);
  EXPECT_GT(t->noise_cells, 5000);
  EXPECT_FALSE(t->noise_fallback);
  EXPECT_GT(t->range_std_m, 0.0);
  EXPECT_LT(t->range_std_m, 0.005);
  EXPECT_GT(t->snr_std_db, 0.0);
  // Aggregation: linear mean of the per-frame SNRs.
  double s = 0;
  for (const auto& m : t->per_frame) s += m.snr_linear;
  EXPECT_NEAR(t->snr_linear, s / 5, 1e-9 * s);
  EXPECT_NEAR(t->snr_db, 10 * std::log10(s / 5), 1e-9);
  // Analytic processed SNR: a²·(Σw_r·Σw_d)²/(σ²·Σw_r²·Σw_d²).
  const auto rg = t->range_gains, dg = t->doppler_gains;
  const double analytic = 0.09 * std::pow(rg.coherent * dg.coherent, 2) / (rg.noise_power * dg.noise_power);
  EXPECT_NEAR(t->snr_db, 10 * std::log10(analytic), 0.5);
  EXPECT_FALSE(t->at_window_edge);
  EXPECT_FALSE(t->at_fov_edge);
  EXPECT_FALSE(t->hint_used);
  EXPECT_GT(t->peak_adc_amplitude, 0.3f);
  EXPECT_FALSE(t->detections.empty());
}

TEST(Target, SelectionHonoursTheRangeWindow) {
  const auto cfg = parse(paper_text());
  // Strong reflector at 6 m (outside the default 0.2–5 m window) and a weaker one at 1.5 m.
  const auto cube = synthesize(cfg, 2, {{6.0, 0, 0, 3.0}, {1.5, 0, -10, 0.5}}, 1.0, 42);
  auto t = measure_target(cube, cfg);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_NEAR(t->range_m, 1.5, 0.01);
  target_options wide;
  wide.window.max_range_m = 8.0;
  auto w = measure_target(cube, cfg, wide);
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_NEAR(w->range_m, 6.0, 0.01);
  // An angle window excluding −10° leaves nothing but the far one, which is out of range.
  target_options narrow;
  narrow.window.min_angle_deg = 0;
  auto n = measure_target(cube, cfg, narrow);
  ASSERT_FALSE(n);
  EXPECT_EQ(n.error().kind, error_kind::no_target);
}

TEST(Target, HintSelectsTheDetectionNearIt) {
  const auto cfg = parse(paper_text());
  const auto cube = synthesize(cfg, 2, {{1.0, 0, -20, 2.0}, {2.0, 0, 15, 0.5}}, 1.0, 43);
  auto strongest = measure_target(cube, cfg);
  ASSERT_TRUE(strongest);
  EXPECT_NEAR(strongest->range_m, 1.0, 0.01);
  target_hint h;
  h.range_m = 2.0;
  auto t = measure_target(cube, cfg, {}, nullptr, &h);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_NEAR(t->range_m, 2.0, 0.01);
  EXPECT_NEAR(t->angle_deg, 15, 1.0);
  EXPECT_TRUE(t->hint_used);
  // With an angle, the hint picks the weaker of two targets inside its range tolerance.
  const auto cube2 = synthesize(cfg, 2, {{2.0, 0, 15, 0.6}, {2.3, 0, -35, 0.5}}, 1.0, 44);
  target_hint ha;
  ha.range_m = 2.15;
  ha.range_tolerance_m = 0.2;
  ha.angle_deg = -30.0;
  auto ta = measure_target(cube2, cfg, {}, nullptr, &ha);
  ASSERT_TRUE(ta) << ta.error().message;
  EXPECT_NEAR(ta->range_m, 2.3, 0.01);
  EXPECT_NEAR(ta->angle_deg, -35, 1.0);
  // A hint where nothing is.
  target_hint nowhere;
  nowhere.range_m = 3.5;
  auto e = measure_target(cube, cfg, {}, nullptr, &nowhere);
  ASSERT_FALSE(e);
  EXPECT_EQ(e.error().kind, error_kind::no_target);
  EXPECT_NE(e.error().message.find("hint 3.50 m"), std::string::npos) << e.error().message;
}

TEST(Target, NoTargetErrorSaysWhereItLookedAndWhatItSaw) {
  const auto cfg = parse(paper_text());
  const auto cube = synthesize(cfg, 2, {}, 1.0, 45);
  auto t = measure_target(cube, cfg);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().kind, error_kind::no_target);
  const auto& msg = t.error().message;
  EXPECT_NE(msg.find("range 0.20-5.00 m"), std::string::npos) << msg;
  EXPECT_NE(msg.find("-60.0 to 60.0 deg"), std::string::npos) << msg;
  EXPECT_NE(msg.find("strongest cell there"), std::string::npos) << msg;
  EXPECT_NE(msg.find("dB above"), std::string::npos) << msg;
  EXPECT_NE(msg.find("2 frames"), std::string::npos) << msg;
}

TEST(Target, PrefersStaticObjectOverStrongerMover) {
  const auto cfg = parse(paper_text());
  const double dv = cfg.derived.velocity_resolution_mps;
  const auto cube = synthesize(cfg, 2, {{1.0, 5 * dv, 0, 3.0}, {2.5, 0, 5, 0.5}}, 1.0, 46);
  auto t = measure_target(cube, cfg);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_NEAR(t->range_m, 2.5, 0.01);
  EXPECT_TRUE(t->is_static);
  target_options any;
  any.window.prefer_static = false;
  auto m = measure_target(cube, cfg, any);
  ASSERT_TRUE(m);
  EXPECT_NEAR(m->range_m, 1.0, 0.01);
  EXPECT_FALSE(m->is_static);
  EXPECT_NEAR(m->velocity_mps, 5 * dv, 0.05);
}

TEST(Target, BackgroundSubtractionFindsTheObjectBehindClutter) {
  const auto cfg = parse(paper_text());
  const std::vector<point> clutter{{1.0, 0, -5, 5.0, 0.2}, {3.1, 0, 30, 2.0, 1.0}};
  const auto bg_cube = synthesize(cfg, 4, clutter, 1.0, 47);
  auto scene_pts = clutter;
  scene_pts.push_back({1.8, 0, 10, 0.4, 0.5});
  const auto scene = synthesize(cfg, 3, scene_pts, 1.0, 48);
  auto bg = build_background_model(bg_cube, cfg);
  ASSERT_TRUE(bg);
  auto raw = measure_target(scene, cfg);
  ASSERT_TRUE(raw);
  EXPECT_NEAR(raw->range_m, 1.0, 0.02);
  auto t = measure_target(scene, cfg, {}, &*bg);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_TRUE(t->background_subtracted);
  EXPECT_NEAR(t->range_m, 1.8, 0.01);
  EXPECT_NEAR(t->angle_deg, 10, 0.5);
  // The peak ADC amplitude is the scene's, clutter included.
  EXPECT_GT(t->peak_adc_amplitude, 5.0f);
}

TEST(Target, AngleSignAndEdgeFlags) {
  const auto cfg = parse(paper_text());
  const auto cube = synthesize(cfg, 2, {{1.5, 0, 57, 1.0}}, 0.5, 49);
  target_options o;
  o.window.max_angle_deg = 70;
  auto t = measure_target(cube, cfg, o);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_NEAR(t->angle_deg, 57, 1.0);
  EXPECT_TRUE(t->at_fov_edge);      // within 5° of the ±60° FoV
  EXPECT_FALSE(t->at_window_edge);  // 13° from the window's 70°
  o.measure.angle_method = doa_method::bartlett;
  auto b = measure_target(cube, cfg, o);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->angle_method, doa_method::bartlett);
  EXPECT_NEAR(b->angle_deg, b->angle_bartlett_deg, 1e-12);
  EXPECT_NEAR(b->angle_deg, 57, 1.0);
}

TEST(Target, SingleChirpPerFrameFallsBackToMedianNoise) {
  // One loop: the RD map has a single (zero-Doppler) column, too few cells for the mean estimate.
  const auto cfg = parse(replace_line(paper_text(), "frameCfg", "frameCfg 0 2 1 0 100 1 0"));
  ASSERT_EQ(cfg.derived.num_loops, 1);
  const double a = 1.0, noise_var = 1.0;
  const auto cube = synthesize(cfg, 8, {{2.0, 0, 0, a}}, noise_var, 50);
  auto t = measure_target(cube, cfg);
  ASSERT_TRUE(t) << t.error().message;
  EXPECT_TRUE(t->noise_fallback);
  EXPECT_GT(t->noise_cells, 100);
  EXPECT_NEAR(t->range_m, 2.0, 0.01);
  const double analytic = a * a * t->range_gains.coherent * t->range_gains.coherent / (noise_var * t->range_gains.noise_power);
  EXPECT_NEAR(t->snr_db, 10 * std::log10(analytic), 1.0);
  EXPECT_NEAR(10 * std::log10(t->noise_power), 10 * std::log10(12 * noise_var * t->range_gains.noise_power), 0.5);
}

TEST(Target, MismatchedCaptureIsAnError) {
  const auto cfg = parse(paper_text());
  radar_cube wrong(1, 16, 12, 256);
  auto t = measure_target(wrong, cfg);
  ASSERT_FALSE(t);
  EXPECT_EQ(t.error().kind, error_kind::mismatch);
}
