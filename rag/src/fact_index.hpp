#pragma once
// The reflection a documented material fact predicts, for the fact index of the store (private to
// llmaterial_rag). A measured Fresnel coefficient is a number that neither BM25 nor a bag-of-words
// embedding can match against "a relative permittivity of about 25", so every chunk's facts are
// turned, at ingest, into the interval of Γ_f (normal incidence) that a body of that material would
// show; retrieval then ranks chunks by how well those intervals fit the measurement
// (docs/architecture.md, "Fact index").
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fact_extraction.hpp"

namespace llmaterial::rag::detail {

/// Bumped whenever fact extraction or the mapping below changes what a chunk predicts: a store
/// whose recorded version differs rebuilds its fact index when opened.
inline constexpr int k_fact_index_version = 2;

struct gamma_interval {
  double lo = 0, hi = 0;
};

/// A measurement's distribution as a split normal: σ_lo below the value, σ_hi above (its 68 %
/// interval). The reasoner and the fact index score documented intervals with the same maths.
struct split_normal {
  double value = 0, sigma_lo = 1, sigma_hi = 1;
  double pdf(double x) const;
  double cdf(double x) const;
  /// Mean density over the uniform interval [a, b] (Occam: broad intervals score lower); the
  /// density at the point when it is narrower than 1e-6.
  double interval_likelihood(double a, double b) const;
  /// Distance of the value from [a, b] in units of σ on that side (0 inside).
  double interval_z(double a, double b) const;
};

/// Γ a *bulk* body described by the fact would show at incidence psi (radians): a conductor
/// [0.97, 1]; an apparent permittivity through the lossless eq. 8; ε′ (with its documented loss)
/// through the complex eq. 8; a half-space ρ as √ρ. Ranges are widened by 5 % (10 % when the text
/// marks the value uncertain), the tolerance of a documented value. nullopt: no dielectric value.
std::optional<gamma_interval> predicted_gamma(const material_fact& f, double psi_rad = 0.0);

/// One row of the fact index.
struct reflection_span {
  std::string material;  ///< as written in the chunk
  std::string kind;      ///< "bulk" | "conductor" | "wall" (a thin-wall example) | "container"
  gamma_interval gamma;
};

/// The spans of one chunk's text: a bulk fact gives predicted_gamma; a thin-wall example (a wall of
/// given thickness with its ρ) gives √ρ; a container (a wall material with a thickness range)
/// gives [0, its quarter-wave maximum 2r/(1 + r²)], r the wall's half-space Γ — a wall can read as
/// anything up to that.
std::vector<reflection_span> reflection_spans(std::string_view chunk_text);

}  // namespace llmaterial::rag::detail
