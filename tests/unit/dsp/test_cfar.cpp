#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "llmaterial/dsp/cfar.hpp"

using namespace llmaterial::dsp;

namespace {

// Square-law cells of complex Gaussian noise summed over `looks` channels: Gamma(looks, 1).
std::vector<float> noise_map(int rows, int cols, int looks, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, std::sqrt(0.5f));
  std::vector<float> m(static_cast<std::size_t>(rows) * cols);
  for (auto& x : m) {
    float s = 0;
    for (int i = 0; i < looks; ++i) {
      const float re = g(rng), im = g(rng);
      s += re * re + im * im;
    }
    x = s;
  }
  return m;
}

double false_alarm_rate(cfar_options o, int looks, unsigned seed) {
  const int rows = 512, cols = 512;
  o.looks = looks;
  o.group_peaks = false;
  o.max_detections = rows * cols;
  auto det = cfar_detector::create(rows, cols, o);
  EXPECT_TRUE(det) << det.error().message;
  const auto map = noise_map(rows, cols, looks, seed);
  auto found = det->detect(map);
  EXPECT_TRUE(found);
  // Count only cells with the full training region, where the design Pfa applies exactly.
  long hits = 0, tested = 0;
  const int m_full = det->training_cells(rows / 2, 0);
  for (const auto& d : *found) hits += det->training_cells(d.row, d.col) == m_full;
  for (int r = 0; r < rows; ++r) tested += det->training_cells(r, 0) == m_full ? cols : 0;
  return static_cast<double>(hits) / static_cast<double>(tested);
}

}  // namespace

TEST(CfarFactor, ClosedFormAndInverse) {
  // α = M·(Pfa^(−1/M) − 1) for square-law detection.
  EXPECT_NEAR(ca_cfar_factor(1e-3, 16), 16 * (std::pow(1e-3, -1.0 / 16) - 1), 1e-9);
  EXPECT_NEAR(ca_cfar_pfa(ca_cfar_factor(1e-4, 24), 24), 1e-4, 1e-9);
  // Gamma(K) cells: the factor solves the generalised equation, and integration lowers it.
  const double a4 = ca_cfar_factor(1e-4, 24, 4);
  EXPECT_NEAR(ca_cfar_pfa(a4, 24, 4) / 1e-4, 1.0, 1e-6);
  EXPECT_LT(a4, ca_cfar_factor(1e-4, 24, 1));
  // OS, K = 1: Π (M−i)/(M−i+α) = Pfa.
  const double os = os_cfar_factor(1e-4, 24, 18);
  double prod = 1;
  for (int i = 0; i < 18; ++i) prod *= (24.0 - i) / (24.0 - i + os);
  EXPECT_NEAR(prod / 1e-4, 1.0, 1e-6);
  // OS, K > 1 (quadrature): self-consistent and close to CA's factor scale ordering.
  const double os4 = os_cfar_factor(1e-4, 24, 18, 4);
  EXPECT_NEAR(os_cfar_pfa(os4, 24, 18, 4) / 1e-4, 1.0, 1e-3);
  EXPECT_LT(os4, os);
}

TEST(CaCfar, FalseAlarmRateWithinDesignOnComplexGaussianNoise) {
  cfar_options o;
  o.kind = cfar_kind::cell_averaging;
  o.pfa = 1e-3;
  const double rate = false_alarm_rate(o, 1, 21);
  EXPECT_GT(rate, o.pfa / 1.5);
  EXPECT_LT(rate, o.pfa * 1.5);
}

TEST(OsCfar, FalseAlarmRateWithinDesignOnComplexGaussianNoise) {
  cfar_options o;
  o.kind = cfar_kind::ordered_statistic;
  o.pfa = 1e-3;
  const double rate = false_alarm_rate(o, 1, 22);
  EXPECT_GT(rate, o.pfa / 1.5);
  EXPECT_LT(rate, o.pfa * 1.5);
}

TEST(CaCfar, FalseAlarmRateWithinDesignOnNonCoherentSum) {
  cfar_options o;
  o.kind = cfar_kind::cell_averaging;
  o.pfa = 1e-3;
  const double rate = false_alarm_rate(o, 12, 23);  // the RD map of 12 virtual channels
  EXPECT_GT(rate, o.pfa / 1.5);
  EXPECT_LT(rate, o.pfa * 1.5);
}

TEST(OsCfar, FalseAlarmRateWithinDesignOnNonCoherentSum) {
  cfar_options o;
  o.kind = cfar_kind::ordered_statistic;
  o.pfa = 1e-3;
  const double rate = false_alarm_rate(o, 4, 24);
  EXPECT_GT(rate, o.pfa / 1.5);
  EXPECT_LT(rate, o.pfa * 1.5);
}

TEST(Cfar, StrongTargetDetectedAtItsCell) {
  for (auto kind : {cfar_kind::cell_averaging, cfar_kind::ordered_statistic}) {
    cfar_options o;
    o.kind = kind;
    o.pfa = 1e-6;
    auto det = cfar_detector::create(128, 32, o);
    ASSERT_TRUE(det);
    auto map = noise_map(128, 32, 1, 25);
    map[100 * 32 + 10] = 1000.0f;  // 30 dB over the noise mean
    auto found = det->detect(map);
    ASSERT_TRUE(found);
    ASSERT_EQ(found->size(), 1u) << to_string(kind);
    EXPECT_EQ((*found)[0].row, 100);
    EXPECT_EQ((*found)[0].col, 10);
    EXPECT_GT((*found)[0].power, (*found)[0].threshold);
  }
}

TEST(Cfar, PeakGroupingLeavesOneDetectionPerIsolatedTarget) {
  const int rows = 256, cols = 32;
  auto map = noise_map(rows, cols, 1, 26);
  // Three spread targets: a Hann-like 5×3 footprint (range × Doppler), one wrapping Doppler.
  const int targets[3][2] = {{40, 16}, {120, 5}, {200, 31}};
  for (const auto& t : targets) {
    for (int dr = -2; dr <= 2; ++dr) {
      for (int dc = -1; dc <= 1; ++dc) {
        const float shape = (dr == 0 ? 1.0f : (std::abs(dr) == 1 ? 0.25f : 0.02f)) * (dc == 0 ? 1.0f : 0.25f);
        map[static_cast<std::size_t>(t[0] + dr) * cols + (t[1] + dc + cols) % cols] += 1e5f * shape;
      }
    }
  }
  for (auto kind : {cfar_kind::cell_averaging, cfar_kind::ordered_statistic}) {
    cfar_options o;
    o.kind = kind;
    o.pfa = 1e-6;
    o.group_peaks = false;
    auto ungrouped = cfar_detector::create(rows, cols, o);
    ASSERT_TRUE(ungrouped);
    o.group_peaks = true;
    auto grouped = cfar_detector::create(rows, cols, o);
    ASSERT_TRUE(grouped);
    auto a = ungrouped->detect(map);
    auto b = grouped->detect(map);
    ASSERT_TRUE(a && b);
    EXPECT_GT(a->size(), 3u) << to_string(kind);
    ASSERT_EQ(b->size(), 3u) << to_string(kind);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ((*b)[static_cast<std::size_t>(i)].row, targets[i][0]);
      EXPECT_EQ((*b)[static_cast<std::size_t>(i)].col, targets[i][1]);
    }
    EXPECT_EQ(grouped->raw_detections().size(), a->size());
  }
}

TEST(Cfar, EdgesCyclicInDopplerTruncatedInRange) {
  cfar_options o;  // guard 2/1, training 4/3
  auto det = cfar_detector::create(64, 16, o);
  ASSERT_TRUE(det);
  const int full = (2 * 6 + 1) * (2 * 4 + 1) - 5 * 3;
  EXPECT_EQ(det->training_cells(32, 0), full);  // column 0 wraps: full region
  EXPECT_EQ(det->training_cells(32, 15), full);
  EXPECT_EQ(det->training_cells(0, 5), 7 * 9 - 3 * 3);  // rows truncated at the edge
  // A strong cell in the last Doppler column raises the first column's threshold (wrap-around).
  std::vector<float> map(64 * 16, 1.0f);
  auto a = det->detect(map);
  ASSERT_TRUE(a);
  map[32 * 16 + 15] = 1e4f;
  map[32 * 16 + 1] = 20.0f;  // would be a detection on a flat floor of 1
  auto b = det->detect(map);
  ASSERT_TRUE(b);
  bool col1 = false;
  for (const auto& d : *b) col1 = col1 || (d.row == 32 && d.col == 1);
  EXPECT_FALSE(col1);
  // Non-cyclic: the column edge truncates instead.
  o.cyclic_cols = false;
  auto lin = cfar_detector::create(64, 16, o);
  ASSERT_TRUE(lin);
  EXPECT_EQ(lin->training_cells(32, 0), 13 * 5 - 5 * 2);
  // A map narrower than the Doppler window shrinks it rather than counting cells twice.
  cfar_options narrow;
  auto one = cfar_detector::create(64, 1, narrow);
  ASSERT_TRUE(one);
  EXPECT_EQ(one->guard_cols(), 0);
  EXPECT_EQ(one->training_cells(32, 0), 13 - 5);
}

TEST(Cfar, InvalidOptionsAreErrors) {
  cfar_options o;
  o.pfa = 0;
  auto a = cfar_detector::create(10, 10, o);
  ASSERT_FALSE(a);
  EXPECT_EQ(a.error().kind, error_kind::invalid_argument);
  o = {};
  o.train_rows = o.train_cols = 0;
  EXPECT_FALSE(cfar_detector::create(10, 10, o));
  EXPECT_FALSE(cfar_detector::create(0, 10, {}));
  auto ok = cfar_detector::create(10, 10, {});
  ASSERT_TRUE(ok);
  std::vector<float> wrong(99);
  auto r = ok->detect(wrong);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().kind, error_kind::invalid_argument);
}
