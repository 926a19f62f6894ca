#include "llmaterial/dsp/fresnel.hpp"

#include <cmath>
#include <sstream>

namespace llmaterial::dsp {

const char* to_string(polarization p) noexcept { return p == polarization::te ? "te" : "tm"; }

namespace {
constexpr double pi = physics::pi;
}  // namespace

result<permittivity_inversion> invert_fresnel(double gamma_f, double psi_rad, polarization pol) {
  if (!std::isfinite(gamma_f) || gamma_f < 0.0 || gamma_f >= 1.0) {
    std::ostringstream os;
    os << "fresnel inversion: Γ_f must be in [0, 1) (got " << gamma_f
       << "); Γ_f ≥ 1 means a conductor-like target, for which ε_r is not defined";
    return fail(error_kind::invalid_argument, os.str());
  }
  if (!std::isfinite(psi_rad) || psi_rad < 0.0 || psi_rad > 89.0 * pi / 180.0) {
    std::ostringstream os;
    os << "fresnel inversion: incidence angle must be in [0°, 89°] (got " << psi_rad * 180.0 / pi << "°)";
    return fail(error_kind::invalid_argument, os.str());
  }
  auto residual_of = [&](double eps) {
    return std::fabs(std::abs(fresnel_half_space(cdouble(eps, 0.0), psi_rad, pol)) - gamma_f);
  };
  // Paper eq. 15 (TM; eq. 16 at ψ = 0) or the TE form: physics::lossless_permittivity_roots.
  const physics::lossless_roots roots = physics::lossless_permittivity_roots(gamma_f, psi_rad, pol);
  permittivity_inversion out;
  out.eps_r = roots.high;
  out.other_root = roots.low;
  // Substitute back into eq. 8 so that a wrong branch can never be reported silently.
  out.residual = residual_of(out.eps_r);
  if (out.eps_r < 1.0 - 1e-9 || out.residual > 1e-6 * std::max(1.0, gamma_f)) {
    std::ostringstream os;
    os << "fresnel inversion: the root ε = " << out.eps_r << " does not reproduce Γ_f = " << gamma_f
       << " at ψ = " << psi_rad * 180.0 / pi << "° (" << to_string(pol) << ", residual " << out.residual
       << "); the incidence is outside the model's validity";
    return fail(error_kind::invalid_argument, os.str());
  }
  return out;
}

cdouble water_permittivity(double freq_hz, double temperature_c) {
  // Liebe, Hufford & Manabe 1991 double-Debye model (materials.md §2, LIEBE).
  const double theta = 300.0 / (273.15 + temperature_c);
  const double eps_s = 77.66 + 103.3 * (theta - 1.0);
  const double eps_1 = 0.0671 * eps_s;
  const double eps_inf = 3.52 - 7.52 * (theta - 1.0);
  const double f1 = 20.20 - 146.0 * (theta - 1.0) + 316.0 * (theta - 1.0) * (theta - 1.0);
  const double f2 = 39.8 * f1;
  const double f = freq_hz / 1e9;
  const cdouble j(0.0, 1.0);
  return eps_inf + (eps_1 - eps_inf) / (1.0 + j * f / f2) + (eps_s - eps_1) / (1.0 + j * f / f1);
}

}  // namespace llmaterial::dsp
