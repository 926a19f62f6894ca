#pragma once
/// Query construction and the built-in (offline) reasoner.
#include <span>
#include <string>

#include "llmaterial/rag/identification.hpp"
#include "llmaterial/rag/measurement.hpp"
#include "llmaterial/rag/store.hpp"

namespace llmaterial::rag {

/// Retrieval query built from the measurement (values, intervals, flags, geometry), not a fixed
/// string: e.g. "relative permittivity 5.6 (4.9–6.4) at 60 GHz; Fresnel reflection coefficient
/// 0.41; dielectric, not a conductor; solid box; which materials have permittivity near 5.6 ...".
std::string build_query(const measurement& m);

/// What the fact index is searched for (store.hpp search_facts): the measured Γ_f as its
/// normal-incidence equivalent (a lossless half-space's Γ at incidence ψ mapped to ψ = 0 through
/// its permittivity, eqs. 8/15), σ from its 68 % interval and at least 3 % of Γ_f (the σ_PEC
/// model error the interval does not carry). A conductor-like measurement searches Γ_f = 1 with σ
/// 0.03. nullopt without a Fresnel coefficient.
std::optional<reflection_target> reflection_target_of(const measurement& m);

/// The built-in reasoner. With hits (RAG): extracts material facts from the retrieved chunks —
/// table rows and sentences that give a permittivity value or range, a reflection coefficient or
/// a conductor statement for a named material, in text it has never seen — scores each candidate
/// against the measured ε_r interval, Γ_f and the flags, and answers the best one, or `unknown`
/// when none fits; numbered reasoning steps cite the chunk ids they use. Without hits (no RAG) it
/// knows only physics: conductor-like → metal (category metal), otherwise "dielectric" of
/// category unknown. Deterministic; thread-safe; < 20 ms for 10 hits.
identification builtin_identify(const measurement& m, std::span<const hit> hits, bool rag);

}  // namespace llmaterial::rag
