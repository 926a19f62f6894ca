#pragma once
/// Fresnel reflection (paper eq. 8), its inversion to permittivity (paper eqs. 15/16), thin
/// multilayer walls (characteristic matrices) and the water Debye model. ε = ε′ − jε″.
#include <complex>
#include <span>

#include "llmaterial/dsp/error.hpp"

namespace llmaterial::dsp {

using cdouble = std::complex<double>;

/// TE: E perpendicular to the plane of incidence; TM: E in it (the paper's "parallel" case).
enum class polarization { te, tm };

const char* to_string(polarization p) noexcept;

/// Amplitude reflection coefficient of a half-space of permittivity `eps` seen from air at
/// incidence angle `theta_rad` from the normal (paper eq. 8 for TM).
cdouble fresnel_half_space(cdouble eps, double theta_rad, polarization pol);

/// One layer of a wall: permittivity and thickness.
struct layer {
  cdouble eps{1.0, 0.0};
  double thickness_m = 0;
};

/// Reflection coefficient of air | layers... | back half-space (eps_back; 1 = air behind,
/// water for a filled container) at `freq_hz` and `theta_rad`. With no layers it equals
/// fresnel_half_space(eps_back, ...).
cdouble multilayer_reflection(std::span<const layer> layers, cdouble eps_back, double theta_rad,
                              double freq_hz, polarization pol);

/// Outcome of inverting |Γ| to a real relative permittivity.
struct permittivity_inversion {
  double eps_r = 0;          ///< the accepted root
  double other_root = 0;     ///< the rejected root of eq. 15 (0 at ψ = 0)
  double residual = 0;       ///< | |Γ(eps_r)| − Γ_f | after substitution into eq. 8
};

/// ε_r from the field reflection magnitude Γ_f ∈ [0, 1) at incidence ψ (paper eq. 15; at ψ = 0
/// eq. 16: ε_r = ((1 + Γ_f)/(1 − Γ_f))²). Lossless assumption. The root is checked by substitution
/// into eq. 8 (TM) or the TE form. Errors: invalid_argument for Γ_f outside [0, 1), ψ outside
/// [0°, 89°], or when no real root reproduces Γ_f (e.g. TM beyond the Brewster angle).
result<permittivity_inversion> invert_fresnel(double gamma_f, double psi_rad,
                                              polarization pol = polarization::tm);

/// Complex permittivity of pure water, Liebe–Hufford–Manabe 1991 double-Debye model
/// (materials.md §2): about 10.9 − j19.7 at 60 GHz and 20 °C.
cdouble water_permittivity(double freq_hz, double temperature_c = 20.0);

}  // namespace llmaterial::dsp
