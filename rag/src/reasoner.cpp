// The built-in (offline) reasoner: reasoner.hpp builtin_identify.
//
// How it decides (the same words appear in its reasoning steps):
//
// 1. Facts. Every retrieved chunk is read for material facts (fact_extraction.hpp): permittivity
//    values and ranges, loss, half-space reflection, apparent permittivity, conductor statements,
//    categories, and container sizes with wall thicknesses. It knows no material by itself.
// 2. Hypotheses, all compared in the space of the measured Fresnel coefficient Γ_f (the quantity
//    the DSP actually estimates; ε_r is a non-linear function of it whose upper interval end blows
//    up near Γ_f = 1):
//    - bulk: the object is a thick body (half-space) of a documented material. A fact's ε′ range
//      (widened by 5 %, 10 % when the text marks it uncertain) with its loss gives a Γ range by
//      paper eq. 8 at the measured incidence, so water (10.9 − j19.7) is compared as the Γ ≈ 0.70
//      it really reflects, i.e. its apparent permittivity ≈ 30, and a stated apparent value is
//      used as such. A conductor fact predicts Γ ∈ [0.97, 1].
//    - container: when the geometry hint is a cylinder whose size matches a documented container
//      (a table with a wall-thickness column), the object is that container's thin wall. Its Γ is
//      the slab reflection (materials.md §4) of the wall material's documented permittivity,
//      sampled over the documented wall thickness range and a 2 GHz band around 61.5 GHz: a wall
//      can read as anything from nearly 0 to its quarter-wave maximum.
// 3. Likelihood of each hypothesis = the measurement's density (a split normal from its 68 %
//    interval) averaged over the Γ values the hypothesis allows. A broad range that merely
//    contains the measurement scores lower than a narrow one that matches it (Occam), so a thin
//    wall, which can produce almost any reading, does not beat a good bulk match by default.
//    Priors, in units of one documented material as a solid body: each documented container type
//    that matches the hint's size weighs 6 (a cup-sized cylinder as likely hollow as solid, with
//    ~60 bulk materials against ~10 container types of a size), and "a material no retrieved
//    chunk describes" weighs 3 with a flat likelihood (open world: a lone weak match stays
//    uncertain). Hint keys "solid"/"hollow"/"wall_thickness_m", when a caller adds them, override.
// 4. Decision: the single best-supported material and its category (category sums are reported
//    beside it and set the confidence; summing first would favour whichever category a knowledge
//    base lists most variants of). `unknown` when no hypothesis comes within 2.5 σ of the
//    measurement or when "undocumented" is the most probable. With conductor_like and no document
//    naming a conductor, physics alone says metal.
// 5. Confidence = posterior of the chosen category × how well the best hypothesis fits × quality
//    factors (low SNR, PRCA normalisation, no calibration, clipping, FoV edge, incidence outside
//    the model, thin-wall ambiguity, uncertain facts).
//
// The stages, each a function over the structs of reasoner_internal.hpp: reading the measurement
// (this file) → collecting facts into candidates and scoring them in bulk (reasoner_candidates.cpp)
// → container hypotheses (reasoner_containers.cpp) → posterior, answer and confidence, citations
// (reasoner_decision.cpp). builtin_identify below runs them in order and writes the steps.
#include "llmaterial/rag/reasoner.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "llmaterial/physics/reflection.hpp"
#include "reasoner_internal.hpp"

namespace llmaterial::rag {

namespace detail {
namespace {

using physics::cdouble;

constexpr double pi = 3.14159265358979323846;
constexpr double deg = pi / 180.0;
constexpr double sigma_floor = 0.01;

measured_gamma gamma_of(const measurement& m, double psi) {
  measured_gamma out;
  if (m.fresnel_coefficient) {
    const auto& f = *m.fresnel_coefficient;
    out.valid = std::isfinite(f.value);
    out.g = std::clamp(f.value, 0.0, 1.0);
    out.s_lo = f.lo ? out.g - *f.lo : 0.05 * out.g + 0.02;
    out.s_hi = f.hi ? *f.hi - out.g : 1.0 - out.g;
  } else if (m.relative_permittivity) {
    // Γ of the lossless ε at the measured incidence: the inverse of eq. 15.
    const auto& e = *m.relative_permittivity;
    auto g_of = [&](double eps) { return physics::reflection_magnitude(cdouble(std::max(1.0, eps), 0), psi); };
    out.valid = std::isfinite(e.value) && e.value >= 1.0;
    out.g = g_of(e.value);
    out.s_lo = e.lo ? out.g - g_of(*e.lo) : 0.05 * out.g + 0.02;
    out.s_hi = e.hi ? g_of(*e.hi) - out.g : 1.0 - out.g;
    out.from_permittivity = true;
  }
  out.s_lo = std::max(out.s_lo, sigma_floor);
  out.s_hi = std::max(out.s_hi, sigma_floor);
  return out;
}

hint_cm hint_of(const measurement& m) {
  const geometry_hint& g = m.geometry;
  hint_cm h;
  h.g = &g;
  h.shape = g.shape;
  if (g.shape == "cylinder") {
    h.diameter_cm = 200 * g.radius_m;
    h.height_cm = 100 * g.height_m;
    h.cylinder = h.diameter_cm > 0 && h.height_cm > 0;
  } else if (g.shape == "sphere") {
    h.diameter_cm = 200 * g.radius_m;
  } else if (g.shape == "box" || g.shape == "plate") {
    h.diameter_cm = 100 * g.width_m;
    h.height_cm = 100 * g.height_m;
  }
  h.hollow = g.hollow;
  if (g.wall_thickness_m) h.wall_mm = 1000 * *g.wall_thickness_m;
  return h;
}

quality assess_quality(const measurement& m, const hint_cm& h) {
  quality q;
  if (m.low_snr) {
    q.factor *= 0.6;
    q.notes.push_back("low SNR");
  }
  if (m.normalization == "prca") {
    q.factor *= 0.6;
    q.notes.push_back("PRCA normalisation (no geometry: \xCE\x93_f biased low for curved objects)");
  } else if (m.low_confidence) {
    q.factor *= 0.75;
    q.notes.push_back("low-confidence flag");
  }
  if (!m.calibrated && m.normalization != "reference") {
    q.factor *= 0.75;
    q.notes.push_back("no sphere calibration");
  }
  if (m.adc_clipping) {
    q.factor *= 0.7;
    q.notes.push_back("ADC clipping (RCS underestimated)");
  }
  if (m.fov_edge) {
    q.factor *= 0.85;
    q.notes.push_back("target at the edge of the field of view");
  }
  if (m.incidence_outside_model) {
    q.factor *= 0.75;
    q.notes.push_back("incidence outside the Fresnel model");
  }
  if (m.near_field && h.shape.empty()) {
    q.factor *= 0.8;
    q.notes.push_back("near field without a geometry hint");
  }
  return q;
}

std::string measurement_step(const measurement& m, const measured_gamma& mg, const hint_cm& h) {
  std::string s = "Measured ";
  if (m.relative_permittivity) {
    const auto& e = *m.relative_permittivity;
    s += "\xCE\xB5_r = " + fmt_eps(e.value);
    if (e.lo) s += " (68 %: " + fmt_eps(*e.lo) + "\xE2\x80\x93" + (e.hi ? fmt_eps(*e.hi) : std::string("open")) + ")";
    if (m.fresnel_coefficient) s += " from ";
  } else if (m.conductor_like) {
    s += "\xCE\xB5_r undefined (conductor-like), ";
  }
  if (m.fresnel_coefficient) {
    const auto& f = *m.fresnel_coefficient;
    s += "\xCE\x93_f = " + fmt(f.value, 3);
    if (f.lo) s += " (" + fmt(*f.lo, 3) + "\xE2\x80\x93" + (f.hi ? fmt(*f.hi, 3) : std::string("1")) + ")";
  } else if (!m.relative_permittivity) {
    s += "no reflectivity";
  }
  s += ", " + m.normalization + " normalisation";
  s += ", " + describe_geometry(h);
  if (m.incidence_deg > 0.5) s += ", incidence " + fmt(m.incidence_deg, 1) + "\xC2\xB0";
  if (m.rcs_m2) s += ", RCS " + fmt_sci(m.rcs_m2->value) + " m\xC2\xB2";
  if (m.snr_db) s += ", SNR " + fmt(m.snr_db->value, 0) + " dB";
  if (mg.from_permittivity) s += " (\xCE\x93_f recomputed from \xCE\xB5_r)";
  return s + ".";
}

reading read_measurement(const measurement& m) {
  reading r;
  r.hint = hint_of(m);
  // Incidence for the Fresnel comparison: spheres and cylinders face the radar with their
  // specular point (ψ = 0); plates and boxes at the reported incidence (conventions.md §4).
  r.psi = (r.hint.shape == "cylinder" || r.hint.shape == "sphere") ? 0.0 : m.incidence_deg * deg;
  r.mg = gamma_of(m, r.psi);
  r.q = assess_quality(m, r.hint);
  return r;
}

// The answer when the documents cannot be used: a conductor is a metal, a dielectric stays unnamed.
void answer_from_physics(const measurement& m, const reading& r, const std::string& why, identification& id,
                         reasoning_log& log) {
  if (m.conductor_like) {
    id.material = "metal";
    id.category = "metal";
    const double glo = m.fresnel_coefficient && m.fresnel_coefficient->lo ? *m.fresnel_coefficient->lo : r.mg.g;
    const double strength = std::clamp((glo - 0.72) / (0.99 - 0.72), 0.0, 1.0);
    id.confidence = std::min(0.95, (0.5 + 0.45 * strength) * r.q.factor);
    log.step("\xCE\x93_f \xE2\x89\xA5 0.85 (conductor-like): the target reflects more than any dielectric "
             "(water stops at |\xCE\x93| \xE2\x89\x88 0.69), so it is a conductor, i.e. a metal. " + why);
    log.step("Which metal cannot be told from reflection alone: every metal reflects more than 99 %.");
    id.candidates.push_back({"metal", "metal", id.confidence});
    log.step("Answer: metal (category metal), confidence " + fmt(id.confidence, 2) + ".");
    return;
  }
  id.material = "unknown dielectric";
  id.category = "unknown";
  id.confidence = 0.0;
  if (r.mg.valid)
    log.step("\xCE\x93_f " + fmt(r.mg.g, 3) + " < 0.85 and not conductor-like: a dielectric, not a conductor.");
  else
    log.step("No reflectivity was measured: neither a conductor nor a dielectric can be established.");
  log.step("Physics alone can tell a conductor from a dielectric but cannot name a dielectric: that needs "
           "documented permittivities. " + why);
  log.step("Answer: unknown dielectric (category unknown).");
}

// Measurement used for conductors when only the flag is known.
measured_gamma comparison_gamma(const measured_gamma& mg, bool conductor_like) {
  measured_gamma mgx = mg;
  if (!mgx.valid && conductor_like) {
    mgx.valid = true;
    mgx.g = 0.95;
    mgx.s_lo = 0.1;
    mgx.s_hi = 0.05;
  }
  return mgx;
}

// What the physics says first.
void physics_step(const measurement& m, const measured_gamma& mg, reasoning_log& log) {
  if (m.conductor_like) {
    log.step("\xCE\x93_f \xE2\x89\xA5 0.85 (conductor-like): more than any dielectric reflects, so a conductor; "
             "\xCE\xB5_r is not defined and is not used.");
  } else {
    log.step("\xCE\x93_f " + fmt(mg.g, 3) + " < 0.85: a dielectric. Each documented material is compared as the "
             "\xCE\x93_f its permittivity and loss produce, so lossy ones (water) count with their apparent "
             "permittivity.");
  }
}

}  // namespace
}  // namespace detail

// ------------------------------------------------------------------------------------------

identification builtin_identify(const measurement& m, std::span<const hit> hits, bool rag) {
  using namespace detail;
  identification id;
  id.backend = "builtin";
  id.rag = rag;
  reasoning_log log{id};
  const reading r = read_measurement(m);

  log.step(measurement_step(m, r.mg, r.hint));
  if (!r.q.notes.empty()) log.step("Quality: " + join(r.q.notes, "; ") + ": confidence lowered.");

  std::vector<material_fact> facts;
  if (rag) facts = extract_facts(hits);

  // ---------------- physics only (no RAG, nothing retrieved, or nothing usable)
  if (!rag) {
    answer_from_physics(m, r, "No knowledge base was used (RAG off).", id, log);
    return id;
  }
  if (hits.empty()) {
    id.warnings.push_back("no chunks were retrieved: answered from physics alone");
    answer_from_physics(m, r, "No chunk was retrieved from the knowledge base.", id, log);
    return id;
  }
  if (!any_usable_fact(facts)) {
    log.step("Read the " + std::to_string(hits.size()) + " retrieved chunks: none states a permittivity, "
             "reflection coefficient or conductor fact for a named material.");
    answer_from_physics(m, r, "", id, log);
    return id;
  }

  // ---------------- candidates from the facts
  evidence ev = collect_candidates(std::move(facts));
  facts_step(ev, hits, log);

  if (!r.mg.valid && !m.conductor_like) {
    answer_from_physics(m, r, "The measurement has no Fresnel coefficient or permittivity to compare with the documents.",
                        id, log);
    return id;
  }

  // Conductor-like with no conductor in the documents: physics decides.
  if (m.conductor_like && !documents_conductor(ev, r.hint)) {
    id.warnings.push_back("conductor-like target but no retrieved chunk names a conductor");
    answer_from_physics(m, r, "No retrieved chunk names a conductor, so the specific metal is not documented.", id, log);
    id.confidence *= 0.8;
    id.candidates.front().score = id.confidence;
    id.reasoning.back() = std::to_string(log.count) + ". Answer: metal (category metal), confidence " +
                          fmt(id.confidence, 2) + ".";
    return id;
  }

  // ---------------- hypotheses, their posterior, the steps and the answer
  const measured_gamma mgx = comparison_gamma(r.mg, m.conductor_like);
  score_bulk(ev, mgx, r.psi);
  std::vector<container_model> conts = container_hypotheses(ev, r.hint, mgx);
  const posterior post = compute_posterior(ev.cands, conts, r.hint);

  citation_order cited{hits, {}};
  physics_step(m, r.mg, log);
  bulk_steps(ev, conts, mgx, cited, log);
  thin_wall_step(ev, conts, r.hint, m.conductor_like, cited, log);
  decide(m, r, ev, conts, post, cited, id, log);
  write_citations(ev, conts, cited, id);
  return id;
}

}  // namespace llmaterial::rag
