#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <complex>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "llmaterial/dsp/fresnel.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/simulator.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;

radar_config paper_cfg(std::string text = std::string(paper_radar_cfg_text())) {
  auto cfg = parse_radar_config(text, "paper.cfg");
  EXPECT_TRUE(cfg) << (cfg ? "" : cfg.error().message);
  return cfg ? *cfg : radar_config{};
}

// Replaces the first line starting with `command` by `replacement`.
std::string with_line(const std::string& text, const std::string& command, const std::string& replacement) {
  std::istringstream in(text);
  std::ostringstream out;
  std::string line;
  bool done = false;
  while (std::getline(in, line)) {
    if (!done && line.rfind(command + " ", 0) == 0) {
      out << replacement << "\n";
      done = true;
    } else {
      out << line << "\n";
    }
  }
  EXPECT_TRUE(done) << command;
  return out.str();
}

// DFT of one chirp at (fractional) bin k.
std::complex<double> dft_at(const radar_cube& cube, int f, int l, int v, double k) {
  std::complex<double> acc = 0;
  for (int n = 0; n < cube.samples; ++n)
    acc += std::complex<double>(cube.at(f, l, v, n)) * std::polar(1.0, -2 * pi * k * n / cube.samples);
  return acc;
}

int peak_bin(const radar_cube& cube, int v) {
  int best = 0;
  double best_p = -1;
  for (int k = 0; k < cube.samples; ++k) {
    const double p = std::norm(dft_at(cube, 0, 0, v, k));
    if (p > best_p) {
      best_p = p;
      best = k;
    }
  }
  return best;
}

scene quiet_scene() {
  scene s;
  s.frames = 1;
  s.noise_std_counts = 0.0;
  return s;
}

scene_object sphere_object(double front_range_m, double az_deg = 0, double radius_m = 0.0315) {
  scene_object o;
  o.name = "sphere";
  o.shape = place_for_measurement({shape_kind::sphere, radius_m, 0, 0, 0}, front_range_m, az_deg);
  return o;
}

}  // namespace

TEST(Simulator, PaperConfigTextMatchesTheShippedFile) {
  std::ifstream f(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg");
  ASSERT_TRUE(f) << "config/iwr6843isk_paper.cfg missing";
  std::ostringstream os;
  os << f.rdbuf();
  EXPECT_EQ(os.str(), std::string(paper_radar_cfg_text()));
}

TEST(Simulator, CatalogueHasTheRequiredMaterials) {
  const std::vector<std::pair<std::string, std::string>> required{
      {"metal", "metal"},          {"soda_lime_glass", "glass"}, {"borosilicate_glass", "glass"},
      {"porcelain", "ceramic"},    {"alumina", "ceramic"},       {"pet", "plastic"},
      {"hdpe", "plastic"},         {"pp", "plastic"},            {"abs", "plastic"},
      {"pmma", "plastic"},         {"dry_wood", "wood"},         {"water", "liquid"},
      {"ice", "mineral"},          {"concrete", "mineral"},      {"foam", "foam"}};
  for (const auto& [name, category] : required) {
    const auto* m = find_material(name);
    ASSERT_NE(m, nullptr) << name;
    EXPECT_EQ(m->category, category) << name;
  }
  EXPECT_EQ(find_material("PET"), find_material("pet"));
  EXPECT_EQ(find_material("Soda-Lime Glass"), find_material("soda_lime_glass"));
  EXPECT_EQ(find_material("unobtainium"), nullptr);
  EXPECT_EQ(find_material("metal")->mat.model, material_model::pec);
  const auto glass = find_material("soda_lime_glass")->mat.bulk.permittivity(60e9);
  EXPECT_DOUBLE_EQ(glass.real(), 6.31);
  EXPECT_DOUBLE_EQ(glass.imag(), -0.26);
  EXPECT_NEAR(find_material("water")->mat.bulk.permittivity(60e9).real(), 10.88, 0.05);
}

TEST(Simulator, PointScattererLandsInItsRangeBin) {
  const radar_config cfg = paper_cfg();
  for (double r : {0.5, 1.0, 1.37, 3.0}) {
    scene s = quiet_scene();
    s.clutter.push_back({{0.0, r, 0.0}, 0.01});
    auto sim = simulate(cfg, s);
    ASSERT_TRUE(sim) << sim.error().message;
    const double expected_bin = r / cfg.derived.range_bin_m;
    const int k = peak_bin(sim->cube, 0);
    EXPECT_NEAR(k, expected_bin, 0.5) << "R = " << r;
    // Sub-bin position: a pure tone's rectangular-window spectrum peaks exactly at its frequency.
    double fine = k, best = 0;
    for (double kk = k - 1.0; kk <= k + 1.0; kk += 0.002) {
      const double p = std::norm(dft_at(sim->cube, 0, 0, 0, kk));
      if (p > best) best = p, fine = kk;
    }
    EXPECT_NEAR(fine, expected_bin, 0.01) << "R = " << r;
    const double b = std::abs(dft_at(sim->cube, 0, 0, 0, k));
    // Positive beat frequency (conventions.md §2): the mirrored bin holds no energy.
    EXPECT_LT(std::norm(dft_at(sim->cube, 0, 0, 0, cfg.derived.num_samples - k)), 1e-3 * b * b);
  }
}

TEST(Simulator, PhaseSlopeAcrossVirtualChannelsEncodesTheAngleSign) {
  // conventions.md §1: a target at +x has positive angle_deg; its round trip is shorter for
  // virtual elements further toward +x, so the phase falls by k·d·sin θ per element of the ULA.
  const radar_config cfg = paper_cfg();
  const auto az = cfg.azimuth_channels();
  ASSERT_EQ(az.size(), 8u);
  for (double angle : {20.0, -35.0}) {
    const double r = 1.5, th = angle * pi / 180;
    scene s = quiet_scene();
    s.clutter.push_back({{r * std::sin(th), r * std::cos(th), 0.0}, 0.01});
    auto sim = simulate(cfg, s);
    ASSERT_TRUE(sim) << sim.error().message;
    const int k = peak_bin(sim->cube, 0);
    const double step = -2 * pi / cfg.derived.wavelength_m * cfg.antenna.spacing_m * std::sin(th);
    for (std::size_t i = 1; i < az.size(); ++i) {
      const double dphi = std::arg(dft_at(sim->cube, 0, 0, az[i], k) / dft_at(sim->cube, 0, 0, az[i - 1], k));
      EXPECT_NEAR(dphi, step, 0.03) << "angle " << angle << " element " << i;
    }
    // Delay-and-sum with steering e^{−jk x sin θ} peaks on the true side.
    auto power_at = [&](double deg) {
      std::complex<double> acc = 0;
      for (int v : az)
        acc += dft_at(sim->cube, 0, 0, v, k) *
               std::polar(1.0, 2 * pi / cfg.derived.wavelength_m * cfg.channels[v].x_m * std::sin(deg * pi / 180));
      return std::norm(acc);
    };
    EXPECT_GT(power_at(angle), 10 * power_at(-angle)) << angle;
  }
}

TEST(Simulator, CalibrationSphereGivesThirtyCounts) {
  const radar_config cfg = paper_cfg();
  scene s = quiet_scene();
  s.objects.push_back(sphere_object(1.0));
  auto sim = simulate(cfg, s);
  ASSERT_TRUE(sim) << sim.error().message;
  double mean_amp = 0;
  for (int n = 0; n < cfg.derived.num_samples; ++n) mean_amp += std::abs(sim->cube.at(0, 0, 0, n));
  mean_amp /= cfg.derived.num_samples;
  EXPECT_NEAR(mean_amp, 30.0, 1.5);
  ASSERT_EQ(sim->truth.size(), 1u);
  const auto& t = sim->truth[0];
  EXPECT_NEAR(t.range_m, 1.0, 1e-9);
  EXPECT_NEAR(t.angle_deg, 0.0, 1e-9);
  EXPECT_NEAR(t.rcs_m2, 0.0029, 0.0002);
  EXPECT_DOUBLE_EQ(t.rcs_m2, t.sigma_pec_m2);
  EXPECT_NEAR(t.fresnel_coefficient, 1.0, 1e-12);
  EXPECT_FALSE(t.relative_permittivity.has_value());
  EXPECT_FALSE(t.apparent_permittivity.has_value());
  EXPECT_NEAR(t.expected_amplitude_counts, mean_amp, 1.0);
}

TEST(Simulator, SameSeedSameCubeDifferentSeedDifferentNoise) {
  const radar_config cfg = paper_cfg();
  scene s;
  s.frames = 2;
  s.objects.push_back(sphere_object(0.9, 5));
  s.clutter.push_back({{0.4, 2.5, -0.2}, 0.05});
  auto a = simulate(cfg, s);
  auto b = simulate(cfg, s);
  s.seed = 2;
  auto c = simulate(cfg, s);
  ASSERT_TRUE(a && b && c);
  EXPECT_EQ(a->cube.data, b->cube.data);
  std::size_t differ = 0;
  double diff2 = 0;
  for (std::size_t i = 0; i < a->cube.data.size(); ++i) {
    differ += a->cube.data[i] != c->cube.data[i];
    diff2 += std::norm(a->cube.data[i] - c->cube.data[i]);
  }
  EXPECT_EQ(differ, a->cube.data.size());
  // Independent noise: the difference has twice the noise power, 2·2σ² per complex sample.
  EXPECT_NEAR(diff2 / a->cube.data.size(), 4 * 2.0 * 2.0, 0.3);
}

TEST(Simulator, NoiseIsWhiteWithTheRequestedStd) {
  const radar_config cfg = paper_cfg();
  scene s;
  s.frames = 2;
  s.noise_std_counts = 3.0;
  auto sim = simulate(cfg, s);
  ASSERT_TRUE(sim) << sim.error().message;
  double si = 0, sq = 0, si2 = 0, sq2 = 0, siq = 0;
  const auto& d = sim->cube.data;
  for (const auto& x : d) {
    si += x.real();
    sq += x.imag();
    si2 += x.real() * x.real();
    sq2 += x.imag() * x.imag();
    siq += x.real() * x.imag();
  }
  const double n = static_cast<double>(d.size());
  EXPECT_NEAR(si / n, 0.0, 0.02);
  EXPECT_NEAR(sq / n, 0.0, 0.02);
  EXPECT_NEAR(std::sqrt(si2 / n), 3.0, 0.03);
  EXPECT_NEAR(std::sqrt(sq2 / n), 3.0, 0.03);
  EXPECT_NEAR(siq / n, 0.0, 0.05);
  // Consecutive chirps are independent (no template-like reuse of the noise).
  double cross = 0;
  const std::size_t chirp = static_cast<std::size_t>(sim->cube.samples);
  for (std::size_t i = 0; i + chirp < d.size(); ++i) cross += (d[i] * std::conj(d[i + chirp])).real();
  EXPECT_NEAR(cross / n / (2 * 9.0), 0.0, 0.01);
}

TEST(Simulator, StaticScenesRepeatExactlyWithoutNoise) {
  const radar_config cfg = paper_cfg();
  scene s = quiet_scene();
  s.frames = 3;
  s.objects.push_back(sphere_object(0.7, -10));
  auto sim = simulate(cfg, s);
  ASSERT_TRUE(sim);
  const auto f0 = sim->cube.frame(0), f2 = sim->cube.frame(2);
  EXPECT_TRUE(std::equal(f0.begin(), f0.end(), f2.begin()));
  EXPECT_EQ(sim->cube.at(0, 0, 3, 17), sim->cube.at(1, 31, 3, 17));
}

TEST(Simulator, MovingTargetRotatesPhaseAcrossLoops) {
  // conventions.md §2: +4π·v·T_r/λ per loop for the same TX slot; positive velocity = receding.
  const radar_config cfg = paper_cfg();
  for (double v : {0.5, -1.2}) {
    scene s = quiet_scene();
    s.frames = 2;
    auto o = sphere_object(1.0, 0, 0.05);
    o.velocity_mps = v;
    s.objects.push_back(o);
    auto sim = simulate(cfg, s);
    ASSERT_TRUE(sim) << sim.error().message;
    const int k = peak_bin(sim->cube, 0);
    const double expected = 4 * pi * v * cfg.derived.loop_period_s / cfg.derived.wavelength_m;
    for (int l = 1; l < 4; ++l) {
      const double dphi = std::arg(dft_at(sim->cube, 0, l, 0, k) / dft_at(sim->cube, 0, l - 1, 0, k));
      EXPECT_NEAR(dphi, expected, 0.02) << "v " << v << " loop " << l;
    }
    // Between frames the body really moves: v·100 ms.
    EXPECT_NEAR(sim->truth[0].velocity_mps, v, 1e-12);
    auto frame_peak = [&](int f) {
      double best = 0, best_k = 0;
      for (double kk = k - 3; kk <= k + 3; kk += 0.02) {
        const double p = std::norm(dft_at(sim->cube, f, 0, 0, kk));
        if (p > best) best = p, best_k = kk;
      }
      return best_k * cfg.derived.range_bin_m;
    };
    EXPECT_NEAR(frame_peak(1) - frame_peak(0), v * cfg.frame.periodicity_ms * 1e-3, 0.01) << v;
  }
}

TEST(Simulator, SeveralTxInOneSlotSumTheirFields) {
  const std::string base(paper_radar_cfg_text());
  const radar_config single = paper_cfg(base);
  const radar_config both = paper_cfg(with_line(base, "chirpCfg 1", "chirpCfg 1 1 0 0 0 0 0 5"));
  ASSERT_EQ(both.channels[4].tx_mask, 5);
  scene s = quiet_scene();
  s.objects.push_back(sphere_object(1.2, 15));
  auto a = simulate(single, s);
  auto b = simulate(both, s);
  ASSERT_TRUE(a && b);
  // Slot 1 of `both` = TX0 + TX2 = slot 0 + slot 1 of the paper config, per RX.
  for (int r = 0; r < 4; ++r) {
    for (int n = 0; n < single.derived.num_samples; n += 37) {
      const auto expected = a->cube.at(0, 0, r, n) + a->cube.at(0, 0, 4 + r, n);
      EXPECT_NEAR(std::abs(b->cube.at(0, 0, 4 + r, n) - expected), 0.0, 1e-3) << r << " " << n;
    }
  }
}

TEST(Simulator, ThinWallReflectionVariesAcrossTheChirp) {
  // materials.md §4: slab resonance makes Γ of a 2 mm glass wall vary ~3× over the sweep; the
  // simulated chirp must carry Γ(f_n) sample by sample (ratio to the same plate in PEC).
  const radar_config cfg = paper_cfg();
  const medium glass = medium::constant({6.31, -0.26});
  scene s = quiet_scene();
  scene_object o;
  o.shape = place_for_measurement({shape_kind::plate, 0, 0.12, 0.12, 0}, 1.0, 0);
  o.mat = material::pec();
  s.objects = {o};
  auto pec = simulate(cfg, s);
  s.objects[0].mat = material::wall(glass, 2.0e-3);
  auto wall = simulate(cfg, s);
  ASSERT_TRUE(pec && wall);
  const int last = cfg.derived.num_samples - 1;
  for (int n : {0, last / 2, last}) {
    const double f = cfg.derived.adc_start_freq_hz + cfg.derived.slope_hz_per_s * n / cfg.derived.sample_rate_hz;
    const std::vector<layer> ls{{cdouble(6.31, -0.26), 2.0e-3}};
    const cdouble gamma = multilayer_reflection(ls, 1.0, 0.0, f, polarization::te);
    const auto ratio = std::complex<double>(wall->cube.at(0, 0, 0, n)) / std::complex<double>(pec->cube.at(0, 0, 0, n));
    EXPECT_NEAR(std::abs(ratio) / std::abs(gamma), 1.0, 0.03) << "sample " << n << " f " << f;
    // The IF model carries e^{+j2πfτ}, the conjugate of the physical phasor: the wall's return
    // relative to metal (Γ = −1) is −conj(Γ), which keeps the wall's effective delay right.
    EXPECT_LT(std::abs(ratio - (-std::conj(gamma))), 0.03 * std::abs(gamma)) << "sample " << n;
  }
  const auto& t = wall->truth[0];
  EXPECT_GT(t.rcs_band_mean_m2, 0);
  EXPECT_NEAR(t.relative_permittivity.value_or(0), 6.31, 1e-12);
}

TEST(Simulator, TruthOfAThickDielectric) {
  const radar_config cfg = paper_cfg();
  scene s = quiet_scene();
  scene_object o;
  o.name = "glass_block";
  o.shape = place_for_measurement({shape_kind::cylinder, 0.04, 0.15, 0, 0}, 0.8, -12);
  o.mat = find_material("soda_lime_glass")->mat;
  o.material_name = "soda_lime_glass";
  o.category = "glass";
  s.objects = {o};
  auto sim = simulate(cfg, s);
  ASSERT_TRUE(sim) << sim.error().message;
  const auto& t = sim->truth[0];
  const double g0 = std::abs(fresnel_half_space({6.31, -0.26}, 0.0, polarization::te));
  EXPECT_NEAR(t.range_m, 0.8, 1e-9);
  EXPECT_NEAR(t.angle_deg, -12.0, 1e-9);
  EXPECT_EQ(t.incidence_deg, 0.0);
  EXPECT_NEAR(t.material_gamma0, g0, 1e-9);
  EXPECT_NEAR(t.fresnel_coefficient, g0, 0.02 * g0);  // 0.2 dB in power
  EXPECT_NEAR(t.relative_permittivity.value_or(0), 6.31, 1e-12);
  ASSERT_TRUE(t.apparent_permittivity.has_value());
  // A lossless inversion of |Γ| of a slightly lossy glass returns a little more than ε′.
  EXPECT_NEAR(*t.apparent_permittivity, 6.35, 0.3);
  EXPECT_EQ(t.geometry.shape, shape_kind::cylinder);
  EXPECT_EQ(t.material, "soda_lime_glass");
  EXPECT_EQ(t.category, "glass");
}

TEST(Simulator, RejectsBadScenesNamingTheField) {
  const radar_config cfg = paper_cfg();
  struct bad_case {
    std::string expect;
    std::function<void(scene&)> edit;
  };
  const std::vector<bad_case> cases{
      {"scene.objects[0] (sphere): geometry: radius_m", [](scene& s) { s.objects[0].shape.shape.radius_m = -0.02; }},
      {"scene.objects[0] (sphere): the body reaches within 1 cm of the radar",
       [](scene& s) { s.objects[0].shape.centre_m = {0, 0.02, 0}; }},
      {"scene.objects[0] (sphere).material: permittivity must have", [](scene& s) {
         s.objects[0].mat = material::half_space(medium::constant({0.5, 0}));
       }},
      {"scene.objects[0] (sphere).wall.layers[0]: thickness_m", [](scene& s) {
         s.objects[0].mat = material::wall(medium::constant({3, 0}), 0.0);
       }},
      {"scene.noise_std_counts", [](scene& s) { s.noise_std_counts = -1; }},
      {"scene.frames", [](scene& s) { s.frames = 0; }},
      {"scene.clutter[0]: rcs_m2", [](scene& s) { s.clutter.push_back({{0, 2, 0}, -1}); }},
  };
  for (const auto& c : cases) {
    scene s = quiet_scene();
    s.objects.push_back(sphere_object(1.0));
    c.edit(s);
    auto sim = simulate(cfg, s);
    ASSERT_FALSE(sim) << c.expect;
    EXPECT_EQ(sim.error().kind, error_kind::invalid_argument);
    EXPECT_NE(sim.error().message.find(c.expect), std::string::npos) << sim.error().message;
  }
}

TEST(Simulator, EightFramePaperCaptureIsFast) {
  const radar_config cfg = paper_cfg();
  scene s;  // defaults: 8 frames, noise 2 counts
  scene_object o;
  o.name = "glass_bottle";
  o.shape = place_for_measurement({shape_kind::cylinder, 0.035, 0.22, 0, 0}, 1.0, 0);
  o.mat = material::wall(medium::constant({6.31, -0.26}), 3e-3);
  s.objects = {o};
  s.clutter.push_back({{0.5, 2.5, -0.3}, 0.05});
  const auto t0 = std::chrono::steady_clock::now();
  auto sim = simulate(cfg, s);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(sim) << sim.error().message;
  EXPECT_EQ(sim->cube.frames, 8);
  EXPECT_EQ(sim->cube.data.size() * 4, 8 * cfg.derived.bytes_per_frame);  // 4 bytes per int16 I/Q
  EXPECT_LT(secs, 2.0);
  RecordProperty("paper_capture_8_frames_s", std::to_string(secs));
}

TEST(Simulator, RejectsRealSampledConfigs) {
  const std::string text = with_line(with_line(std::string(paper_radar_cfg_text()), "adcCfg", "adcCfg 2 0"),
                                     "adcbufCfg", "adcbufCfg -1 1 1 1 1");
  auto cfg = parse_radar_config(text, "real.cfg");
  if (!cfg) GTEST_SKIP() << "parser rejects real sampling itself: " << cfg.error().message;
  scene s = quiet_scene();
  auto sim = simulate(*cfg, s);
  ASSERT_FALSE(sim);
  EXPECT_EQ(sim.error().kind, error_kind::invalid_config);
}
