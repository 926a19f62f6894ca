#include "llmaterial/dsp/fresnel.hpp"

#include <cmath>
#include <sstream>

namespace llmaterial::dsp {

const char* to_string(polarization p) noexcept { return p == polarization::te ? "te" : "tm"; }

namespace {

constexpr double pi = 3.14159265358979323846;

// Normal component of the wave number in a medium, normalised by k0: sqrt(ε − sin²θ). The
// principal branch gives Im ≤ 0 for ε = ε′ − jε″, i.e. a wave that decays into the medium
// under the e^{+jωt} convention used throughout (materials.md §0).
cdouble normal_index(cdouble eps, double sin2) { return std::sqrt(eps - sin2); }

// Tilted optical admittance of a medium (free-space admittance = 1): TE: n·cosθ_i, TM: ε/(n·cosθ_i).
cdouble admittance(cdouble eps, double sin2, polarization pol) {
  const cdouble q = normal_index(eps, sin2);
  return pol == polarization::te ? q : eps / q;
}

}  // namespace

cdouble fresnel_half_space(cdouble eps, double theta_rad, polarization pol) {
  const double c = std::cos(theta_rad);
  const double s2 = std::sin(theta_rad) * std::sin(theta_rad);
  const cdouble q = normal_index(eps, s2);
  // Paper eq. 8 (TM): Γ = (ε cosψ − √(ε − sin²ψ)) / (ε cosψ + √(ε − sin²ψ)).
  if (pol == polarization::tm) return (eps * c - q) / (eps * c + q);
  return (c - q) / (c + q);
}

cdouble multilayer_reflection(std::span<const layer> layers, cdouble eps_back, double theta_rad,
                              double freq_hz, polarization pol) {
  // Characteristic-matrix method (Macleod): [B C]ᵀ = Π M_i · [1 η_back]ᵀ, Y = C/B,
  // M_i = [[cos δ, j sin δ / η_i], [j η_i sin δ, cos δ]], δ_i = k0·d_i·√(ε_i − sin²θ).
  const double s2 = std::sin(theta_rad) * std::sin(theta_rad);
  const double k0 = 2.0 * pi * freq_hz / 299'792'458.0;
  const cdouble j(0.0, 1.0);
  cdouble B(1.0, 0.0);
  cdouble C = admittance(eps_back, s2, pol);
  for (auto it = layers.rbegin(); it != layers.rend(); ++it) {
    const cdouble eta = admittance(it->eps, s2, pol);
    const cdouble delta = k0 * it->thickness_m * normal_index(it->eps, s2);
    const cdouble cd = std::cos(delta), sd = std::sin(delta);
    const cdouble nb = cd * B + j * sd / eta * C;
    const cdouble nc = j * eta * sd * B + cd * C;
    B = nb;
    C = nc;
  }
  const cdouble Y = C / B;
  const cdouble eta0 = admittance(cdouble(1.0, 0.0), s2, pol);
  const cdouble gamma = (eta0 - Y) / (eta0 + Y);
  // The admittance form gives the TE sign of fresnel_half_space, and the opposite sign for TM
  // (the magnetic-field convention); flip TM so both functions agree when there are no layers.
  return pol == polarization::tm ? -gamma : gamma;
}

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
  const double a = (1.0 + gamma_f) / (1.0 - gamma_f);
  const double c = std::cos(psi_rad), c2 = c * c;
  const double s2 = std::sin(psi_rad) * std::sin(psi_rad);

  auto residual_of = [&](double eps) {
    return std::fabs(std::abs(fresnel_half_space(cdouble(eps, 0.0), psi_rad, pol)) - gamma_f);
  };

  permittivity_inversion out;
  if (pol == polarization::te) {
    // |Γ_TE| = (q − cosψ)/(q + cosψ) with q = √(ε − sin²ψ) ⇒ ε = a²cos²ψ + sin²ψ (one root).
    out.eps_r = a * a * c2 + s2;
    out.other_root = 0.0;
  } else {
    // Paper eq. 15: below Brewster, εcosψ/q = a ⇒ cos²ψ·ε² − a²·ε + a²·sin²ψ = 0.
    // At ψ = 0 this is eq. 16, ε = a² (the other root is 0).
    const double disc = a * a * a * a - 4.0 * c2 * a * a * s2;
    if (disc < 0.0) {
      std::ostringstream os;
      os << "fresnel inversion: no real permittivity gives Γ_f = " << gamma_f << " at ψ = "
         << psi_rad * 180.0 / pi << "° (TM)";
      return fail(error_kind::invalid_argument, os.str());
    }
    const double root_hi = (a * a + std::sqrt(disc)) / (2.0 * c2);
    const double root_lo = (a * a - std::sqrt(disc)) / (2.0 * c2);
    out.eps_r = root_hi;
    out.other_root = root_lo;
  }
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
