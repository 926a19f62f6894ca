#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <fstream>
#include <random>
#include <sstream>
#include <vector>

#include "llmaterial/dsp/beamforming.hpp"

using namespace llmaterial::dsp;

namespace {

constexpr double pi = 3.14159265358979323846;

// The ISK azimuth ULA: 8 virtual elements at d = 2.418 mm, λ = 4.90 mm (paper profile).
linear_array isk_ula() {
  std::vector<double> x;
  for (int i = 0; i < 8; ++i) x.push_back(i * 2.418e-3);
  auto a = make_linear_array(x, 4.8952e-3);
  EXPECT_TRUE(a);
  return *a;
}

struct source {
  double angle_deg;
  double power;
};

// Snapshots of uncorrelated sources (random phase per snapshot) plus white noise of variance
// noise_var per element, using the physical phase −2π·x·sinθ/λ (conventions.md §2).
snapshot_matrix snapshots(const linear_array& arr, const std::vector<source>& src, double noise_var, int k,
                          unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ph(0, 2 * pi);
  std::normal_distribution<double> g(0, std::sqrt(noise_var / 2));
  snapshot_matrix y(arr.size(), k);
  for (int s = 0; s < k; ++s) {
    std::vector<std::complex<double>> amp;
    for (const auto& q : src) amp.push_back(std::polar(std::sqrt(q.power), ph(rng)));
    for (int i = 0; i < arr.size(); ++i) {
      std::complex<double> v(g(rng), g(rng));
      for (std::size_t q = 0; q < src.size(); ++q) {
        v += amp[q] * std::polar(1.0, -2 * pi * arr.x_m[static_cast<std::size_t>(i)] *
                                          std::sin(src[q].angle_deg * pi / 180) / arr.wavelength_m);
      }
      y(i, s) = std::complex<float>(v);
    }
  }
  return y;
}

std::vector<double> grid(double lo, double hi, double step) {
  std::vector<double> g;
  for (double a = lo; a <= hi + 1e-9; a += step) g.push_back(a);
  return g;
}

}  // namespace

TEST(Beamforming, SteeringVectorSignConvention) {
  const auto arr = isk_ula();
  array_vector a;
  steering_vector(arr, 20.0, a);
  ASSERT_EQ(a.size(), 8);
  // Element at larger x sees a more negative phase for a source toward +x.
  const double expected = -2 * pi * arr.x_m[1] * std::sin(20 * pi / 180) / arr.wavelength_m;
  EXPECT_NEAR(std::arg(a[1] / a[0]), expected, 1e-12);
  EXPECT_NEAR(std::abs(a[7]), 1.0, 1e-12);
}

TEST(Beamforming, SourceAtPlus20DegIsReportedAtPlus20) {
  const auto arr = isk_ula();
  const auto y = snapshots(arr, {{20.0, 1.0}}, 0.01, 32, 31);
  array_matrix r;
  ASSERT_TRUE(sample_covariance(y, true, r));
  for (auto m : {doa_method::bartlett, doa_method::capon}) {
    auto s = spatial_spectrum::create(arr, r, m);
    ASSERT_TRUE(s);
    const auto e = estimate_doa(*s);
    EXPECT_NEAR(e.angle_deg, 20.0, 0.1) << to_string(m);
    EXPECT_GT(e.angle_deg, 0.0);
    EXPECT_FALSE(e.at_search_edge);
  }
}

TEST(Beamforming, SingleSourceDoaWithinTenthDegreeAt20dB) {
  const auto arr = isk_ula();
  for (unsigned seed = 0; seed < 10; ++seed) {
    const double truth = -40.0 + 8.3 * seed;
    const auto y = snapshots(arr, {{truth, 1.0}}, 0.01, 64, 100 + seed);  // 20 dB per element
    array_matrix r;
    ASSERT_TRUE(sample_covariance(y, true, r));
    auto capon = spatial_spectrum::create(arr, r, doa_method::capon);
    auto bart = spatial_spectrum::create(arr, r, doa_method::bartlett);
    ASSERT_TRUE(capon && bart);
    EXPECT_NEAR(estimate_doa(*capon).angle_deg, truth, 0.1) << truth;
    EXPECT_NEAR(estimate_doa(*bart).angle_deg, truth, 0.1) << truth;
  }
}

TEST(Beamforming, RefinementConvergesBelowHundredthDegree) {
  const auto arr = isk_ula();
  const auto y = snapshots(arr, {{13.37, 1.0}}, 0.0, 4, 32);
  array_matrix r;
  ASSERT_TRUE(sample_covariance(y, true, r));
  auto s = spatial_spectrum::create(arr, r, doa_method::capon);
  ASSERT_TRUE(s);
  doa_options o;
  o.grid_step_deg = 2.0;  // a coarse grid: the refinement does the work
  const auto e = estimate_doa(*s, o);
  EXPECT_NEAR(e.angle_deg, 13.37, 0.01);
  EXPECT_NEAR(e.grid_angle_deg, 14.0, 1e-9);
}

TEST(Beamforming, CaponResolvesTwoCloseSourcesBartlettDoesNot) {
  const auto arr = isk_ula();
  const auto y = snapshots(arr, {{0.0, 1.0}, {9.0, 1.0}}, 0.01, 64, 33);  // 20 dB each
  array_matrix r;
  ASSERT_TRUE(sample_covariance(y, true, r));
  const auto angles = grid(-30, 40, 0.05);
  std::vector<double> p(angles.size());
  int peaks[8];

  auto capon = spatial_spectrum::create(arr, r, doa_method::capon);
  ASSERT_TRUE(capon);
  capon->evaluate(angles, p);
  const int nc = find_spectrum_peaks(p, 10.0, peaks);
  ASSERT_EQ(nc, 2);
  double a0 = angles[static_cast<std::size_t>(peaks[0])], a1 = angles[static_cast<std::size_t>(peaks[1])];
  if (a0 > a1) std::swap(a0, a1);
  EXPECT_NEAR(a0, 0.0, 1.5);
  EXPECT_NEAR(a1, 9.0, 1.5);

  auto bart = spatial_spectrum::create(arr, r, doa_method::bartlett);
  ASSERT_TRUE(bart);
  bart->evaluate(angles, p);
  const int nb = find_spectrum_peaks(p, 10.0, peaks);
  EXPECT_EQ(nb, 1);
  EXPECT_NEAR(angles[static_cast<std::size_t>(peaks[0])], 4.5, 1.5);  // between the two
}

TEST(Beamforming, ForwardBackwardCovarianceIsHermitianAndPersymmetric) {
  const auto arr = isk_ula();
  const auto y = snapshots(arr, {{-10.0, 1.0}, {25.0, 0.5}}, 0.1, 5, 34);
  array_matrix r;
  ASSERT_TRUE(sample_covariance(y, true, r));
  const int n = 8;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      EXPECT_NEAR(std::abs(r(i, j) - std::conj(r(j, i))), 0.0, 1e-9);
      EXPECT_NEAR(std::abs(r(i, j) - r(n - 1 - j, n - 1 - i)), 0.0, 1e-9);
    }
  }
  // Plain covariance: (1/K) Σ y yᴴ.
  array_matrix plain;
  ASSERT_TRUE(sample_covariance(y, false, plain));
  std::complex<double> r01 = 0;
  for (int s = 0; s < 5; ++s) r01 += std::complex<double>(y(0, s)) * std::conj(std::complex<double>(y(1, s)));
  EXPECT_NEAR(std::abs(plain(0, 1) - r01 / 5.0), 0.0, 1e-6);
}

TEST(Beamforming, SpectraNormalisation) {
  // White noise of variance σ²: both spectra read σ²/n; a strong source reads its power.
  const auto arr = isk_ula();
  array_matrix r = array_matrix::Identity(8, 8) * 2.0;
  auto b = spatial_spectrum::create(arr, r, doa_method::bartlett);
  auto c = spatial_spectrum::create(arr, r, doa_method::capon, 0.0);
  ASSERT_TRUE(b && c);
  EXPECT_NEAR(b->power(17.0), 2.0 / 8, 1e-12);
  EXPECT_NEAR(c->power(-33.0), 2.0 / 8, 1e-12);
  EXPECT_EQ(c->loading_applied(), 0.0);
  auto loaded = spatial_spectrum::create(arr, r, doa_method::capon);
  ASSERT_TRUE(loaded);
  EXPECT_NEAR(loaded->loading_applied(), capon_default_loading * 2.0, 1e-12);
}

TEST(Beamforming, ErrorsOnBadInput) {
  EXPECT_FALSE(make_linear_array({}, 5e-3));
  EXPECT_FALSE(make_linear_array({0.0, 1e-3}, 0.0));
  EXPECT_FALSE(make_linear_array(std::vector<double>(40, 0.0), 5e-3));
  const auto arr = isk_ula();
  array_matrix r = array_matrix::Identity(4, 4);
  auto s = spatial_spectrum::create(arr, r, doa_method::capon);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().kind, error_kind::invalid_argument);
  array_matrix zero = array_matrix::Zero(8, 8);
  EXPECT_FALSE(spatial_spectrum::create(arr, zero, doa_method::capon));
  snapshot_matrix none(8, 0);
  array_matrix out;
  EXPECT_FALSE(sample_covariance(none, true, out));
}

TEST(Beamforming, PaperConfigAzimuthArray) {
  std::ifstream f(std::string(LLMATERIAL_SOURCE_DIR) + "/config/iwr6843isk_paper.cfg");
  std::ostringstream os;
  os << f.rdbuf();
  auto cfg = parse_radar_config(os.str(), "paper.cfg");
  ASSERT_TRUE(cfg) << cfg.error().message;
  auto arr = azimuth_array(*cfg);
  ASSERT_TRUE(arr);
  ASSERT_EQ(arr->size(), 8);
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(arr->x_m[static_cast<std::size_t>(i)], i * 2.418e-3, 1e-12);
  EXPECT_NEAR(arr->wavelength_m, cfg->derived.wavelength_m, 1e-15);
}

TEST(Beamforming, FindSpectrumPeaksOrdersStrongestFirst) {
  const std::vector<double> p{0, 1, 0, 5, 0, 3, 0, 0.001, 0};
  int idx[2];
  const int n = find_spectrum_peaks(p, 20.0, idx);  // 0.001 is 37 dB down: dropped
  EXPECT_EQ(n, 3);
  EXPECT_EQ(idx[0], 3);
  EXPECT_EQ(idx[1], 5);
}
