#include "llmaterial/dsp/beamforming.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

// Hot loops are compiled twice, an AVX2 body and the baseline (SSE2) default, chosen once at
// load time by the CPU (GCC target_clones). LLMATERIAL_SIMD_BASELINE_ONLY builds the default
// only (to check that both give the same results); so do non-x86 targets.
#if defined(LLMATERIAL_SIMD_BASELINE_ONLY) || !(defined(__x86_64__) || defined(__i386__))
#define LLM_SIMD_CLONES
#else
#define LLM_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#endif

namespace llmaterial::dsp {

namespace {
constexpr double pi = 3.14159265358979323846;
constexpr double deg = pi / 180.0;
}  // namespace

const char* to_string(doa_method m) noexcept { return m == doa_method::bartlett ? "bartlett" : "capon"; }

result<linear_array> make_linear_array(std::vector<double> x_m, double wavelength_m) {
  if (x_m.empty() || static_cast<int>(x_m.size()) > max_array_elements) {
    return fail(error_kind::invalid_argument, "beamforming: an array needs 1.." + std::to_string(max_array_elements) +
                                                  " elements (got " + std::to_string(x_m.size()) + ")");
  }
  for (double x : x_m) {
    if (!std::isfinite(x)) return fail(error_kind::invalid_argument, "beamforming: non-finite element position");
  }
  if (!(wavelength_m > 0) || !std::isfinite(wavelength_m)) {
    return fail(error_kind::invalid_argument, "beamforming: wavelength_m must be > 0 (got " + std::to_string(wavelength_m) + ")");
  }
  return linear_array{std::move(x_m), wavelength_m};
}

result<linear_array> azimuth_array(const radar_config& cfg) {
  const auto az = cfg.azimuth_channels();
  if (az.empty()) return fail(error_kind::invalid_config, cfg.source + ": no azimuth virtual channel");
  std::vector<double> x;
  x.reserve(az.size());
  for (int v : az) x.push_back(cfg.channels.at(static_cast<std::size_t>(v)).x_m);
  return make_linear_array(std::move(x), cfg.derived.wavelength_m);
}

void steering_vector(const linear_array& array, double angle_deg, array_vector& out) {
  const int n = array.size();
  out.resize(n);
  const double k = -2.0 * pi * std::sin(angle_deg * deg) / array.wavelength_m;
  for (int i = 0; i < n; ++i) out[i] = std::polar(1.0, k * array.x_m[static_cast<std::size_t>(i)]);
}

result<void> sample_covariance(const Eigen::Ref<const snapshot_matrix>& y, bool forward_backward, array_matrix& r) {
  const int n = static_cast<int>(y.rows());
  const int k = static_cast<int>(y.cols());
  if (n < 1 || n > max_array_elements) {
    return fail(error_kind::invalid_argument, "sample_covariance: " + std::to_string(n) + " elements (max " +
                                                  std::to_string(max_array_elements) + ")");
  }
  if (k < 1) return fail(error_kind::invalid_argument, "sample_covariance: no snapshots");
  r.setZero(n, n);
  // Lower triangle, in plain real arithmetic (std::complex's operator* adds a NaN-recovery branch
  // per product; the values are the same): r_ij += y_i·conj(y_j).
  double re[max_array_elements * max_array_elements], im[max_array_elements * max_array_elements];
  std::fill_n(re, n * n, 0.0);
  std::fill_n(im, n * n, 0.0);
  for (int s = 0; s < k; ++s) {
    double yr[max_array_elements], yi[max_array_elements];
    for (int i = 0; i < n; ++i) {
      yr[i] = y(i, s).real();
      yi[i] = y(i, s).imag();
    }
    for (int j = 0; j < n; ++j) {
      const double cr = yr[j], ci = -yi[j];
      for (int i = j; i < n; ++i) {
        re[j * n + i] += yr[i] * cr - yi[i] * ci;
        im[j * n + i] += yr[i] * ci + yi[i] * cr;
      }
    }
  }
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) r(i, j) = std::complex<double>(re[j * n + i], im[j * n + i]);
  for (int j = 0; j < n; ++j) {
    for (int i = j; i < n; ++i) {
      r(i, j) /= k;
      r(j, i) = std::conj(r(i, j));
    }
  }
  if (forward_backward) {
    // J·R*·J flips both indices; average in place over each (i, j)/(n−1−i, n−1−j) pair.
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const int ii = n - 1 - i, jj = n - 1 - j;
        if (j * n + i > jj * n + ii) continue;  // each pair once
        const std::complex<double> a = r(i, j), b = r(ii, jj);
        r(i, j) = 0.5 * (a + std::conj(b));
        r(ii, jj) = 0.5 * (b + std::conj(a));
      }
    }
  }
  return {};
}

result<spatial_spectrum> spatial_spectrum::create(const linear_array& array, const array_matrix& r,
                                                  doa_method method, double loading) {
  const int n = array.size();
  if (n < 1 || r.rows() != n || r.cols() != n) {
    return fail(error_kind::invalid_argument, "spatial_spectrum: covariance is " + std::to_string(r.rows()) + "x" +
                                                  std::to_string(r.cols()) + ", array has " + std::to_string(n) + " elements");
  }
  if (!(loading >= 0) || !std::isfinite(loading)) {
    return fail(error_kind::invalid_argument, "spatial_spectrum: loading must be >= 0");
  }
  spatial_spectrum s;
  s.array_ = &array;
  s.method_ = method;
  s.a_.resize(n);
  if (method == doa_method::bartlett) {
    s.m_ = r;
    s.prepare_uniform();
    return s;
  }
  const double mean_diag = r.diagonal().real().sum() / n;
  s.loading_ = loading * mean_diag;
  array_matrix loaded = r;
  for (int i = 0; i < n; ++i) loaded(i, i) += s.loading_;
  Eigen::LLT<array_matrix> llt(loaded);
  if (llt.info() != Eigen::Success || !(mean_diag > 0)) {
    return fail(error_kind::invalid_argument, "spatial_spectrum: covariance is not positive definite after loading "
                                              "(zero snapshots or a zero-power array?)");
  }
  s.m_ = llt.solve(array_matrix::Identity(n, n));
  s.prepare_uniform();
  return s;
}

void spatial_spectrum::prepare_uniform() {
  const auto& x = array_->x_m;
  const int n = array_->size();
  uniform_ = false;
  if (n < 2) return;
  const double dx = x[1] - x[0];
  if (!(std::fabs(dx) > 0)) return;
  for (int i = 2; i < n; ++i) {
    if (std::fabs(x[static_cast<std::size_t>(i)] - x[0] - i * dx) > 1e-9 * std::fabs(dx) * n) return;
  }
  diag_sums_.setZero(n);
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) diag_sums_[i - j] += m_(i, j);
  psi_per_sin_ = 2.0 * pi * dx / array_->wavelength_m;
  uniform_ = true;
}

double spatial_spectrum::quadratic_form(double sin_theta) const {
  const int n = array_->size();
  if (uniform_) {
    // Plain real arithmetic: std::complex's operator* takes a NaN-recovery branch per product.
    const double cr = std::cos(psi_per_sin_ * sin_theta), ci = std::sin(psi_per_sin_ * sin_theta);
    double er = cr, ei = ci, acc = 0;
    for (int m = 1; m < n; ++m) {
      acc += diag_sums_[m].real() * er - diag_sums_[m].imag() * ei;
      const double t = er * cr - ei * ci;
      ei = er * ci + ei * cr;
      er = t;
    }
    return diag_sums_[0].real() + 2.0 * acc;
  }
  a_.resize(n);
  const double k = -2.0 * pi * sin_theta / array_->wavelength_m;
  for (int i = 0; i < n; ++i) a_[i] = std::polar(1.0, k * array_->x_m[static_cast<std::size_t>(i)]);
  std::complex<double> q = 0;
  for (int j = 0; j < n; ++j) {
    std::complex<double> mj = 0;
    for (int i = 0; i < n; ++i) mj += std::conj(a_[i]) * m_(i, j);
    q += mj * a_[j];
  }
  return q.real();
}

double spatial_spectrum::power(double angle_deg) const { return power_at_sine(std::sin(angle_deg * deg)); }

double spatial_spectrum::power_at_sine(double u) const { return power_from_form(quadratic_form(u)); }

double spatial_spectrum::power_from_form(double q) const {
  const int n = array_->size();
  if (method_ == doa_method::bartlett) return q / (static_cast<double>(n) * n);
  return q > 0 ? 1.0 / q : std::numeric_limits<double>::infinity();
}

void spatial_spectrum::evaluate(std::span<const double> angles_deg, std::span<double> out) const {
  const std::size_t n = std::min(angles_deg.size(), out.size());
  for (std::size_t i = 0; i < n; ++i) out[i] = power(angles_deg[i]);
}

namespace {

double grid_step(const doa_options& o) { return o.grid_step_deg > 0 ? o.grid_step_deg : 0.5; }

int grid_points(const doa_options& o) {
  return std::max(1, static_cast<int>(std::floor((o.max_angle_deg - o.min_angle_deg) / grid_step(o) + 1e-9)) + 1);
}

// sinθ along the uniform grid by the Chebyshev recurrence sin(x+h) = 2cos h·sin x − sin(x−h):
// one libm call less per grid angle, drift ~1e-14 over a few hundred steps.
template <class F>
void for_each_grid_sine(const doa_options& o, F&& f) {
  const double step = grid_step(o);
  const int points = grid_points(o);
  const double two_cos = 2.0 * std::cos(step * deg);
  double s_prev = std::sin((o.min_angle_deg - step) * deg), s_cur = std::sin(o.min_angle_deg * deg);
  for (int i = 0; i < points; ++i) {
    f(i, s_cur);
    const double s_next = two_cos * s_cur - s_prev;
    s_prev = s_cur;
    s_cur = s_next;
  }
}

// Σ_{m=1}^{n−1} (cr_m·er_m,i − ci_m·ei_m,i) for `count` grid angles from i0 (the uniform-array
// quadratic form of spatial_spectrum::quadratic_form, term by term in the same order).
// Compiled for AVX2 and the SSE2 baseline; the same operations in both.
LLM_SIMD_CLONES
void grid_forms(const double* __restrict er, const double* __restrict ei, int points, int i0, int count,
                const double* __restrict cr, const double* __restrict ci, int n, double* __restrict acc) {
  for (int i = 0; i < count; ++i) acc[i] = 0.0;
  for (int m = 1; m < n; ++m) {
    const double* r = er + static_cast<std::size_t>(m - 1) * points + i0;
    const double* q = ei + static_cast<std::size_t>(m - 1) * points + i0;
    const double a = cr[m], b = ci[m];
    for (int i = 0; i < count; ++i) acc[i] += a * r[i] - b * q[i];
  }
}

}  // namespace

result<doa_grid> doa_grid::create(const linear_array& array, const doa_options& o) {
  const int n = array.size();
  if (n < 1) return fail(error_kind::invalid_argument, "doa_grid: empty array");
  doa_grid g;
  g.opt_ = o;
  g.n_ = n;
  g.points_ = grid_points(o);
  g.sine_.resize(static_cast<std::size_t>(g.points_));
  for_each_grid_sine(o, [&](int i, double s) { g.sine_[static_cast<std::size_t>(i)] = s; });
  // The uniform-array test and ψ exactly as spatial_spectrum::prepare_uniform makes them.
  const auto& x = array.x_m;
  bool uniform = n >= 2 && std::fabs(x[1] - x[0]) > 0;
  for (int i = 2; uniform && i < n; ++i) {
    if (std::fabs(x[static_cast<std::size_t>(i)] - x[0] - i * (x[1] - x[0])) > 1e-9 * std::fabs(x[1] - x[0]) * n) uniform = false;
  }
  if (!uniform) return g;
  g.psi_per_sin_ = 2.0 * pi * (x[1] - x[0]) / array.wavelength_m;
  const std::size_t pts = static_cast<std::size_t>(g.points_);
  g.er_.resize(static_cast<std::size_t>(n - 1) * pts);
  g.ei_.resize(static_cast<std::size_t>(n - 1) * pts);
  for (std::size_t i = 0; i < pts; ++i) {
    // The phasor recurrence of quadratic_form, step by step.
    const double cr = std::cos(g.psi_per_sin_ * g.sine_[i]), ci = std::sin(g.psi_per_sin_ * g.sine_[i]);
    double er = cr, ei = ci;
    for (int m = 1; m < n; ++m) {
      g.er_[static_cast<std::size_t>(m - 1) * pts + i] = er;
      g.ei_[static_cast<std::size_t>(m - 1) * pts + i] = ei;
      const double t = er * cr - ei * ci;
      ei = er * ci + ei * cr;
      er = t;
    }
  }
  return g;
}

namespace {

// Golden-section refinement around the grid peak, shared by both estimate_doa forms.
doa_estimate refine_doa(const spatial_spectrum& s, const doa_options& o, int best, double best_p, int points) {
  const double step = grid_step(o);
  doa_estimate e;
  e.grid_angle_deg = o.min_angle_deg + best * step;
  e.at_search_edge = best == 0 || best == points - 1;
  const double lo = std::max(o.min_angle_deg, e.grid_angle_deg - step);
  const double hi = std::min(o.max_angle_deg, e.grid_angle_deg + step);
  double p_ref = 0;
  // The spectrum in dB and linear has the same arg-max; the linear value is what callers report.
  const double x = maximize_golden_section([&](double a) { return s.power(a); }, lo, hi,
                                           std::max(o.tolerance_deg, 1e-9), &p_ref);
  if (p_ref >= best_p) {
    e.angle_deg = x;
    e.power = p_ref;
  } else {  // cannot happen on a unimodal bracket, but never report worse than the grid
    e.angle_deg = e.grid_angle_deg;
    e.power = best_p;
  }
  return e;
}

}  // namespace

doa_estimate estimate_doa(const spatial_spectrum& s, const doa_options& o) {
  int best = 0;
  double best_p = -1;
  for_each_grid_sine(o, [&](int i, double u) {
    const double p = s.power_at_sine(u);
    if (p > best_p) {
      best_p = p;
      best = i;
    }
  });
  return refine_doa(s, o, best, best_p, grid_points(o));
}

doa_estimate estimate_doa(const spatial_spectrum& s, const doa_grid& g) {
  const int n = s.array_->size();
  if (n != g.n_) return estimate_doa(s, g.opt_);
  int best = 0;
  double best_p = -1;
  if (s.uniform_ && g.psi_per_sin_ != 0 && s.psi_per_sin_ == g.psi_per_sin_) {
    double cr[max_array_elements], ci[max_array_elements];
    for (int m = 0; m < n; ++m) {
      cr[m] = s.diag_sums_[m].real();
      ci[m] = s.diag_sums_[m].imag();
    }
    constexpr int chunk = 64;
    double acc[chunk];
    for (int i0 = 0; i0 < g.points_; i0 += chunk) {
      const int count = std::min(chunk, g.points_ - i0);
      grid_forms(g.er_.data(), g.ei_.data(), g.points_, i0, count, cr, ci, n, acc);
      for (int i = 0; i < count; ++i) {
        const double p = s.power_from_form(cr[0] + 2.0 * acc[i]);
        if (p > best_p) {
          best_p = p;
          best = i0 + i;
        }
      }
    }
  } else if (!s.uniform_ && g.psi_per_sin_ == 0) {
    for (int i = 0; i < g.points_; ++i) {
      const double p = s.power_at_sine(g.sine_[static_cast<std::size_t>(i)]);
      if (p > best_p) {
        best_p = p;
        best = i;
      }
    }
  } else {
    return estimate_doa(s, g.opt_);
  }
  return refine_doa(s, g.opt_, best, best_p, g.points_);
}

int find_spectrum_peaks(std::span<const double> p, double floor_db, std::span<int> out) {
  const int n = static_cast<int>(p.size());
  if (n < 3) return 0;
  double pmax = 0;
  for (double v : p) pmax = std::max(pmax, v);
  const double floor_lin = pmax * std::pow(10.0, -std::fabs(floor_db) / 10.0);
  int total = 0, kept = 0;
  const int cap = static_cast<int>(out.size());
  for (int i = 1; i + 1 < n; ++i) {
    if (!(p[i] > p[i - 1] && p[i] >= p[i + 1] && p[i] >= floor_lin)) continue;
    ++total;
    // Insertion into the strongest-first list, dropping the weakest when full.
    int pos = kept;
    while (pos > 0 && p[out[pos - 1]] < p[i]) --pos;
    if (pos >= cap) continue;
    const int last = std::min(kept, cap - 1);
    for (int j = last; j > pos; --j) out[j] = out[j - 1];
    out[pos] = i;
    kept = std::min(kept + 1, cap);
  }
  return total;
}

}  // namespace llmaterial::dsp
