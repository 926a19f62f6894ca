#pragma once
/// Fresnel reflection (paper eq. 8), its checked inversion to permittivity (paper eqs. 15/16),
/// thin multilayer walls and the water Debye model. ε = ε′ − jε″. The reflection formulas
/// themselves are llmaterial/physics/reflection.hpp; this adds the validated inversion.
#include <complex>
#include <span>

#include "llmaterial/dsp/error.hpp"
#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::dsp {

using cdouble = std::complex<double>;

// The formulas live once, in the header-only llmaterial_physics (shared with llmaterial_rag).
using physics::polarization;
using physics::layer;
using physics::fresnel_half_space;     ///< paper eq. 8 (TM) and its TE form
using physics::multilayer_reflection;  ///< walls of layers (characteristic matrices)

const char* to_string(polarization p) noexcept;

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
