// Fact index spans (fact_index.hpp).
#include "fact_index.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <utility>

#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::rag::detail {

namespace {

using physics::cdouble;
constexpr double conductor_gamma_lo = 0.97;
}

double split_normal::pdf(double x) const {
  const double c = 2.0 / (std::sqrt(2 * std::numbers::pi) * (sigma_lo + sigma_hi));
  const double z = (x - value) / (x < value ? sigma_lo : sigma_hi);
  return c * std::exp(-0.5 * z * z);
}

double split_normal::cdf(double x) const {
  auto phi = [](double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); };
  const double wl = sigma_lo / (sigma_lo + sigma_hi), wh = sigma_hi / (sigma_lo + sigma_hi);
  if (x <= value) return wl * 2 * phi((x - value) / sigma_lo);
  return wl + wh * (2 * phi((x - value) / sigma_hi) - 1);
}

double split_normal::interval_likelihood(double a, double b) const {
  if (b < a) std::swap(a, b);
  if (b - a < 1e-6) return pdf(0.5 * (a + b));
  return (cdf(b) - cdf(a)) / (b - a);
}

double split_normal::interval_z(double a, double b) const {
  if (b < a) std::swap(a, b);
  if (value < a) return (a - value) / sigma_hi;
  if (value > b) return (value - b) / sigma_lo;
  return 0;
}

std::optional<gamma_interval> predicted_gamma(const material_fact& f, double psi) {
  const double tol = f.uncertain ? 0.10 : 0.05;
  if (f.conductor && !f.eps && !f.apparent) return gamma_interval{conductor_gamma_lo, 1.0};
  auto lossless = [&](double e) { return physics::reflection_magnitude(cdouble(std::max(1.0, e), 0.0), psi); };
  if (f.apparent) return gamma_interval{lossless(f.apparent->lo * (1 - tol)), lossless(f.apparent->hi * (1 + tol))};
  if (f.eps) {
    double im_lo = 0, im_hi = 0;
    if (f.eps_imag) {
      im_lo = f.eps_imag->lo;
      im_hi = f.eps_imag->hi;
    } else if (f.tan_delta) {
      im_lo = f.tan_delta->lo * f.eps->lo;
      im_hi = f.tan_delta->hi * f.eps->hi;
    }
    const double g1 = physics::reflection_magnitude(cdouble(std::max(1.0, f.eps->lo * (1 - tol)), -im_lo), psi);
    const double g2 = physics::reflection_magnitude(cdouble(std::max(1.0, f.eps->hi * (1 + tol)), -im_hi), psi);
    return gamma_interval{std::min(g1, g2), std::max(g1, g2)};
  }
  if (f.rho) {
    const double lo = std::sqrt(std::max(0.0, f.rho->lo * (1 - 2 * tol)));
    const double hi = std::sqrt(std::min(1.0, f.rho->hi * (1 + 2 * tol)));
    return gamma_interval{lo, hi};
  }
  return std::nullopt;
}

std::vector<reflection_span> reflection_spans(std::string_view chunk_text) {
  std::vector<reflection_span> out;
  for (const material_fact& f : extract_facts(chunk_text)) {
    reflection_span s;
    s.material = f.material;
    if (f.is_container()) {
      // The wall's own ε′ (the row's value): quarter-wave maximum of a lossless slab of it.
      if (!f.eps) continue;
      const double tol = f.uncertain ? 0.10 : 0.05;
      const double r = physics::reflection_magnitude(cdouble(std::max(1.0, f.eps->hi * (1 + tol)), 0.0));
      s.kind = "container";
      s.gamma = {0.0, 2 * r / (1 + r * r)};
    } else if (f.thin_wall_example) {
      if (!f.rho) continue;  // a wall's ε′ alone says nothing about what the wall reads
      s.kind = "wall";
      s.gamma = {std::sqrt(std::max(0.0, f.rho->lo * 0.9)), std::sqrt(std::min(1.0, f.rho->hi * 1.1))};
    } else {
      auto g = predicted_gamma(f);
      if (!g) continue;
      s.kind = f.conductor && !f.eps && !f.apparent ? "conductor" : "bulk";
      s.gamma = *g;
    }
    if (!std::isfinite(s.gamma.lo) || !std::isfinite(s.gamma.hi) || s.gamma.hi < s.gamma.lo) continue;
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace llmaterial::rag::detail
