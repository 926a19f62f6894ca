#include "reflection_model.hpp"

#include <cmath>
#include <limits>

namespace llmaterial::rag::detail {

namespace {
constexpr double pi = 3.14159265358979323846;
constexpr double c0 = 299792458.0;

// √ε with the branch of a passive medium (Im ≤ 0 for ε″ ≥ 0 in the e^{+jωt} convention).
cdouble passive_sqrt(cdouble z) {
  cdouble r = std::sqrt(z);
  if (r.imag() > 0) r = -r;
  if (r.real() < 0) r = -r;
  return r;
}
}  // namespace

double gamma_half_space(cdouble eps, double psi_rad) noexcept {
  const double c = std::cos(psi_rad), s = std::sin(psi_rad);
  const cdouble root = passive_sqrt(eps - s * s);
  const cdouble num = eps * c - root;
  const cdouble den = eps * c + root;
  if (std::abs(den) == 0) return 1.0;
  return std::min(1.0, std::abs(num / den));
}

double permittivity_from_gamma(double g, double psi_rad) noexcept {
  if (!(g < 1.0)) return std::numeric_limits<double>::infinity();
  if (g <= 0) return 1.0;
  const double a = (1 + g) / (1 - g);
  const double c = std::cos(psi_rad), s = std::sin(psi_rad);
  if (std::abs(s) < 1e-9) return a * a;
  const double a2 = a * a;
  const double disc = a2 * a2 - 4 * a2 * c * c * s * s;
  if (disc < 0) return a2;
  return (a2 + std::sqrt(disc)) / (2 * c * c);
}

double slab_power_reflection(cdouble eps, double thickness_m, double frequency_hz) noexcept {
  const cdouble n = passive_sqrt(eps);
  const cdouble g1 = (1.0 - n) / (1.0 + n);
  const double k0 = 2 * pi * frequency_hz / c0;
  const cdouble delta = k0 * thickness_m * n;
  const cdouble e = std::exp(cdouble(0, -2) * delta);
  const cdouble gamma = g1 * (1.0 - e) / (1.0 - g1 * g1 * e);
  return std::min(1.0, std::norm(gamma));
}

}  // namespace llmaterial::rag::detail
