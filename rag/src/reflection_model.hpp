#pragma once
// Reflection physics the built-in reasoner needs to compare documented permittivities with a
// measured Fresnel coefficient (private to llmaterial_rag). The formulas are those of
// docs/physics.md §5 (paper eqs. 8, 15, 16) and materials.md §0 (slab); they are repeated here
// because llmaterial_rag does not include llmaterial_dsp.
#include <complex>

namespace llmaterial::rag::detail {

using cdouble = std::complex<double>;

/// |Γ_TM| of a half-space of complex permittivity eps = ε′ − jε″ at incidence psi (radians,
/// 0 = normal). Paper eq. 8.
double gamma_half_space(cdouble eps, double psi_rad = 0.0) noexcept;

/// Lossless inversion of a Fresnel coefficient at incidence psi (paper eq. 15, + root; eq. 16
/// at psi = 0). g must be in [0, 1); returns +inf for g ≥ 1.
double permittivity_from_gamma(double g, double psi_rad = 0.0) noexcept;

/// Power reflection |Γ|² of a single slab (wall) of permittivity eps and thickness d at normal
/// incidence and frequency f, air on both sides (ITU-R P.2040 §2.2.2).
double slab_power_reflection(cdouble eps, double thickness_m, double frequency_hz) noexcept;

}  // namespace llmaterial::rag::detail
