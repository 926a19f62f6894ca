#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "llmaterial/dsp/em_estimation.hpp"

using namespace llmaterial::dsp;

namespace {
constexpr double pi = 3.14159265358979323846;

radar_config paper_cfg() {
  std::ifstream f(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg");
  std::ostringstream os;
  os << f.rdbuf();
  auto cfg = parse_radar_config(os.str(), "paper.cfg");
  EXPECT_TRUE(cfg) << cfg.error().message;
  return *cfg;
}

target_stats stats_for(double snr_linear, double range_m, double angle_deg = 0.0) {
  target_stats t;
  t.range_m = range_m;
  t.angle_deg = angle_deg;
  t.snr_linear = snr_linear;
  t.snr_std_linear = 0.01 * snr_linear;
  t.frames = 8;
  t.noise_cells = 5000;
  t.azimuth_elements = 8;
  return t;
}

// A stand-in σ_PEC model with a known closed form: a vertical cylinder in the near field,
// σ ≈ π·a·R (materials.md §6). The real pipeline passes the physical-optics model.
double cylinder_pec(const geometry_hint& g, double r, double) { return pi * g.radius_m * r; }
}  // namespace

TEST(EmEstimation, BeamwidthOfEightElementArray) {
  const auto cfg = paper_cfg();
  // conventions.md §3: ≈12.8° for 8 elements; exactly 12.96° at d = 2.418 mm, λ = 4.895 mm.
  EXPECT_NEAR(azimuth_beamwidth_rad(cfg) * 180 / pi, 12.96, 0.01);
}

TEST(EmEstimation, CalibrationRoundTripRecoversRcs) {
  const auto cfg = paper_cfg();
  const double k_true = 3.0e9, r_cal = 1.0, a = 0.0315;
  const double sigma_eff = pi * a * a * std::pow(r_cal / (r_cal + a), 2);
  auto cal = make_calibration(stats_for(k_true * sigma_eff / std::pow(r_cal, 4), r_cal), 0.063, cfg, "proc-v1");
  ASSERT_TRUE(cal) << cal.error().message;
  EXPECT_NEAR(cal->k_m2 / k_true, 1.0, 1e-9);
  EXPECT_NEAR(cal->sigma_cal_m2, 3.117e-3, 1e-5);  // π(0.063/2)²
  EXPECT_LT(cal->sigma_cal_effective_m2, cal->sigma_cal_m2);
  EXPECT_GT(cal->k_rel_uncertainty, 0.0);
  EXPECT_LT(cal->k_rel_uncertainty, 0.05);

  const double sigma = 0.02, r = 1.4;
  auto em = estimate_em(stats_for(k_true * sigma / std::pow(r, 4), r), &*cal, cfg, {});
  ASSERT_TRUE(em) << em.error().message;
  ASSERT_TRUE(em->rcs_m2);
  EXPECT_NEAR(*em->rcs_m2 / sigma, 1.0, 1e-9);
  EXPECT_LT(em->rcs_iv->lo, sigma);
  EXPECT_GT(*em->rcs_iv->hi, sigma);
  // ρ = σ / (ΔR·R·Δθ), paper eq. 7.
  const double prca = cfg.derived.range_resolution_m * r * azimuth_beamwidth_rad(cfg);
  EXPECT_NEAR(em->prca_m2, prca, 1e-12);
  EXPECT_NEAR(*em->reflection_coefficient, sigma / prca, 1e-12);
  EXPECT_TRUE(em->flags.calibrated);
  EXPECT_EQ(em->flags.normalization, normalization_mode::prca);
  EXPECT_TRUE(em->flags.low_confidence);
}

TEST(EmEstimation, GeometryModeInvertsPermittivity) {
  const auto cfg = paper_cfg();
  calibration cal;
  cal.k_m2 = 2.0e9;
  cal.k_rel_uncertainty = 0.03;
  geometry_hint g{shape_kind::cylinder, 0.04, 0.2, 0, 0, {}, {}};
  const double r = 0.9, eps = 6.0;
  const double g0 = (std::sqrt(eps) - 1) / (std::sqrt(eps) + 1);
  const double sigma = g0 * g0 * cylinder_pec(g, r, 0);
  em_options opt;
  opt.geometry = g;
  opt.pec_model = cylinder_pec;
  auto em = estimate_em(stats_for(cal.k_m2 * sigma / std::pow(r, 4), r, 10.0), &cal, cfg, opt);
  ASSERT_TRUE(em) << em.error().message;
  EXPECT_EQ(em->flags.normalization, normalization_mode::geometry);
  EXPECT_NEAR(*em->fresnel_coefficient, g0, 1e-9);
  ASSERT_TRUE(em->relative_permittivity);
  EXPECT_NEAR(*em->relative_permittivity, eps, 1e-6);  // cylinder: ψ = 0 whatever the azimuth
  EXPECT_EQ(em->flags.incidence_deg, 0.0);
  EXPECT_LT(em->permittivity_iv->lo, eps);
  ASSERT_TRUE(em->permittivity_iv->hi);
  EXPECT_GT(*em->permittivity_iv->hi, eps);
  EXPECT_FALSE(em->flags.conductor_like);
  EXPECT_TRUE(em->flags.near_field);  // 2·0.2²/λ ≈ 16 m
}

TEST(EmEstimation, PlateUsesAzimuthAsIncidence) {
  const auto cfg = paper_cfg();
  calibration cal;
  cal.k_m2 = 2.0e9;
  geometry_hint g{shape_kind::plate, 0, 0.1, 0.15, 0, {}, {}};
  auto flat = [](const geometry_hint&, double r, double) { return pi * r * r; };
  const double eps = 4.0, psi = 20.0, r = 1.2;
  const double gam = std::abs(fresnel_half_space({eps, 0}, psi * pi / 180, polarization::tm));
  em_options opt;
  opt.geometry = g;
  opt.pec_model = flat;
  auto em = estimate_em(stats_for(cal.k_m2 * gam * gam * pi * r * r / std::pow(r, 4), r, -psi), &cal, cfg, opt);
  ASSERT_TRUE(em) << em.error().message;
  EXPECT_NEAR(em->flags.incidence_deg, psi, 1e-9);
  EXPECT_NEAR(*em->relative_permittivity, eps, 1e-6);
}

TEST(EmEstimation, MetalIsConductorLikeWithNullPermittivity) {
  const auto cfg = paper_cfg();
  calibration cal;
  cal.k_m2 = 2.0e9;
  geometry_hint g{shape_kind::cylinder, 0.035, 0.2, 0, 0, {}, {}};
  em_options opt;
  opt.geometry = g;
  opt.pec_model = cylinder_pec;
  const double r = 0.7;
  // 0.5 dB above the PEC prediction: Γ_f clamps to 1 and the note says why.
  const double sigma = 1.122 * cylinder_pec(g, r, 0);
  auto em = estimate_em(stats_for(cal.k_m2 * sigma / std::pow(r, 4), r), &cal, cfg, opt);
  ASSERT_TRUE(em);
  EXPECT_TRUE(em->flags.conductor_like);
  EXPECT_FALSE(em->relative_permittivity);
  EXPECT_DOUBLE_EQ(*em->fresnel_coefficient, 1.0);
  EXPECT_GT(*em->fresnel_unclamped, 1.0);
}

TEST(EmEstimation, ReferenceModeNeedsNoCalibration) {
  const auto cfg = paper_cfg();
  em_options opt;
  reference_measurement ref{stats_for(1e6, 1.0)};
  opt.reference = ref;
  auto em = estimate_em(stats_for(1e6 * 0.16, 1.0), nullptr, cfg, opt);
  ASSERT_TRUE(em) << em.error().message;
  EXPECT_EQ(em->flags.normalization, normalization_mode::reference);
  EXPECT_FALSE(em->rcs_m2);
  EXPECT_NEAR(*em->fresnel_coefficient, 0.4, 1e-9);
  EXPECT_NEAR(*em->relative_permittivity, std::pow(1.4 / 0.6, 2), 1e-6);
}

TEST(EmEstimation, WithoutCalibrationOnlyGeometricParameters) {
  const auto cfg = paper_cfg();
  auto em = estimate_em(stats_for(1e5, 1.0), nullptr, cfg, {});
  ASSERT_TRUE(em);
  EXPECT_FALSE(em->rcs_m2);
  EXPECT_FALSE(em->fresnel_coefficient);
  EXPECT_FALSE(em->flags.calibrated);
  EXPECT_NEAR(em->snr_db, 50.0, 1e-9);
  bool noted = false;
  for (const auto& n : em->notes) noted |= n.find("llmaterial calibrate") != std::string::npos;
  EXPECT_TRUE(noted);
}

TEST(EmEstimation, CalibrationMismatchListsTheField) {
  auto cfg = paper_cfg();
  auto cal = make_calibration(stats_for(1e5, 1.0), 0.063, cfg, "proc-v1");
  ASSERT_TRUE(cal);
  EXPECT_TRUE(check_calibration(*cal, cfg, "proc-v1"));
  auto other = cfg;
  other.profile.rx_gain = 30;
  auto r = check_calibration(*cal, other, "proc-v1");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::mismatch);
  EXPECT_NE(r.error().message.find("rx_gain=158"), std::string::npos) << r.error().message;
  auto p = check_calibration(*cal, cfg, "proc-v2");
  ASSERT_FALSE(p);
  EXPECT_NE(p.error().message.find("processing"), std::string::npos);
}

TEST(EmEstimation, RejectsBadInput) {
  const auto cfg = paper_cfg();
  EXPECT_FALSE(make_calibration(stats_for(1e5, 1.0), -0.063, cfg, "p"));
  EXPECT_FALSE(make_calibration(stats_for(1e5, 1.0), std::nan(""), cfg, "p"));
  EXPECT_FALSE(estimate_em(stats_for(std::nan(""), 1.0), nullptr, cfg, {}));
  em_options opt;
  geometry_hint bad_hint;
  bad_hint.shape = shape_kind::cylinder;
  bad_hint.radius_m = -0.01;
  bad_hint.height_m = 0.1;
  opt.geometry = bad_hint;
  opt.pec_model = cylinder_pec;
  auto bad = estimate_em(stats_for(1e5, 1.0), nullptr, cfg, opt);
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("radius_m"), std::string::npos);
}
