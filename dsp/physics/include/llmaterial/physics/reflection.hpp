#pragma once
/// Reflection physics, in one place: Fresnel reflection of a half-space (paper eq. 8), its
/// lossless inversion to a permittivity (paper eqs. 15/16), and walls of one or more layers
/// (characteristic matrices; a single slab as in ITU-R P.2040 §2.2.2). docs/physics.md §5 has the
/// derivations and assumptions.
///
/// Header-only, no dependencies beyond the standard library: the target `llmaterial_physics`
/// is linked by llmaterial_dsp (which measures Γ_f and inverts it) and by llmaterial_rag (which
/// predicts the Γ_f a documented material would give), so both read the same formulas while the
/// two libraries still never include each other.
///
/// Conventions: ε = ε′ − jε″ (e^{+jωt}; a lossy medium has ε″ > 0), angles in radians from the
/// normal, air (ε = 1) on the incident side.
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <span>

namespace llmaterial::physics {

using cdouble = std::complex<double>;

inline constexpr double speed_of_light_mps = 299'792'458.0;
inline constexpr double pi = 3.14159265358979323846;

/// TE: E perpendicular to the plane of incidence; TM: E in it (the paper's "parallel" case).
enum class polarization { te, tm };

/// One layer of a wall: permittivity and thickness.
struct layer {
  cdouble eps{1.0, 0.0};
  double thickness_m = 0;
};

/// Normal component of the wave number in a medium, normalised by k0: √(ε − sin²θ). The
/// principal branch gives Im ≤ 0 for ε″ ≥ 0, i.e. a wave that decays into the medium.
inline cdouble normal_index(cdouble eps, double sin2_theta) { return std::sqrt(eps - sin2_theta); }

/// Tilted optical admittance of a medium (free space = 1): TE n·cosθ, TM ε/(n·cosθ).
inline cdouble admittance(cdouble eps, double sin2_theta, polarization pol) {
  const cdouble q = normal_index(eps, sin2_theta);
  return pol == polarization::te ? q : eps / q;
}

/// Amplitude reflection coefficient of a half-space of permittivity `eps` at incidence
/// `theta_rad`. Paper eq. 8 (TM): Γ = (ε cosψ − √(ε − sin²ψ)) / (ε cosψ + √(ε − sin²ψ));
/// TE: (cosψ − √(ε − sin²ψ)) / (cosψ + √(ε − sin²ψ)).
inline cdouble fresnel_half_space(cdouble eps, double theta_rad, polarization pol) {
  const double c = std::cos(theta_rad);
  const double s2 = std::sin(theta_rad) * std::sin(theta_rad);
  const cdouble q = normal_index(eps, s2);
  if (pol == polarization::tm) return (eps * c - q) / (eps * c + q);
  return (c - q) / (c + q);
}

/// |Γ_TM| of a half-space (eq. 8), at most 1 (1 where the denominator vanishes).
inline double reflection_magnitude(cdouble eps, double theta_rad = 0.0) {
  const double c = std::cos(theta_rad);
  const cdouble q = normal_index(eps, std::sin(theta_rad) * std::sin(theta_rad));
  const cdouble den = eps * c + q;
  if (std::abs(den) == 0) return 1.0;
  return std::min(1.0, std::abs((eps * c - q) / den));
}

/// Reflection coefficient of air | layers... | back half-space (eps_back; 1 = air behind, water
/// for a filled container) at `freq_hz` and `theta_rad`, by the characteristic-matrix method
/// (Macleod): [B C]ᵀ = Π M_i · [1 η_back]ᵀ, Y = C/B, Γ = (η0 − Y)/(η0 + Y), with
/// M_i = [[cos δ, j sin δ / η_i], [j η_i sin δ, cos δ]] and δ_i = k0·d_i·√(ε_i − sin²θ).
/// With no layers it equals fresnel_half_space(eps_back, ...) (TM sign flipped to match it).
inline cdouble multilayer_reflection(std::span<const layer> layers, cdouble eps_back, double theta_rad,
                                     double freq_hz, polarization pol) {
  const double s2 = std::sin(theta_rad) * std::sin(theta_rad);
  const double k0 = 2.0 * pi * freq_hz / speed_of_light_mps;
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
  // The admittance form gives the TE sign of fresnel_half_space and the opposite sign for TM
  // (the magnetic-field convention); flip TM so both functions agree when there are no layers.
  return pol == polarization::tm ? -gamma : gamma;
}

/// Power reflection |Γ|² of one slab (a wall) of permittivity `eps` and thickness `thickness_m`
/// with air on both sides, at normal incidence and `freq_hz` (≤ 1).
inline double slab_power_reflection(cdouble eps, double thickness_m, double freq_hz) {
  const layer wall[1] = {layer{eps, thickness_m}};
  return std::min(1.0, std::norm(multilayer_reflection(wall, cdouble(1.0, 0.0), 0.0, freq_hz, polarization::tm)));
}

/// The two real roots of the lossless inversion of |Γ| = gamma_f ∈ [0, 1) at incidence psi.
/// With a = (1 + Γ_f)/(1 − Γ_f): TM (paper eq. 15) cos²ψ·ε² − a²·ε + a²·sin²ψ = 0, whose
/// discriminant a²(a² − sin²2ψ) is never negative since a ≥ 1; at ψ = 0 this is eq. 16, ε = a²
/// (the other root 0). TE: ε = a²cos²ψ + sin²ψ (one root; `low` = 0). The caller picks `high`
/// (the root that reproduces Γ_f below Brewster) and should substitute it back into eq. 8.
struct lossless_roots {
  double high = 1;
  double low = 0;
};
inline lossless_roots lossless_permittivity_roots(double gamma_f, double psi_rad, polarization pol = polarization::tm) {
  const double a = (1.0 + gamma_f) / (1.0 - gamma_f);
  const double c2 = std::cos(psi_rad) * std::cos(psi_rad);
  const double s2 = std::sin(psi_rad) * std::sin(psi_rad);
  if (pol == polarization::te) return {a * a * c2 + s2, 0.0};
  const double disc = std::max(0.0, a * a * a * a - 4.0 * c2 * a * a * s2);
  return {(a * a + std::sqrt(disc)) / (2.0 * c2), (a * a - std::sqrt(disc)) / (2.0 * c2)};
}

/// The lossless ε_r whose TM reflection at psi is gamma_f (the high root of eq. 15; eq. 16 at
/// ψ = 0): 1 for Γ_f ≤ 0, +∞ for Γ_f ≥ 1 (a conductor has no finite ε_r).
inline double lossless_permittivity(double gamma_f, double psi_rad = 0.0) {
  if (!(gamma_f < 1.0)) return std::numeric_limits<double>::infinity();
  if (gamma_f <= 0) return 1.0;
  return lossless_permittivity_roots(gamma_f, psi_rad).high;
}

}  // namespace llmaterial::physics
