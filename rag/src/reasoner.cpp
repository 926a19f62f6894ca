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
#include "llmaterial/rag/reasoner.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numeric>
#include <set>
#include <string_view>

#include "fact_extraction.hpp"
#include "fact_index.hpp"
#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::rag {

namespace {

using physics::cdouble;
using detail::material_fact;
using detail::value_range;

constexpr double pi = 3.14159265358979323846;
constexpr double deg = pi / 180.0;
constexpr double z_unknown = 2.5;          // no hypothesis within this many σ → unknown
constexpr double conductor_gamma_lo = 0.97;
// Prior weights, in units of "one documented material as a solid body".
constexpr double undocumented_prior = 3.0;  // none of the documented materials
// Each documented container type whose size matches a cylinder hint. A cup- or bottle-sized
// cylinder is taken to be as likely hollow as solid; a knowledge base describes some 60 materials
// that could make a solid body and some 10 container types of a given size, hence 6 per container
// type. A fixed weight, so that the balance does not depend on how many chunks retrieval returned.
constexpr double container_row_prior = 6.0;

// ------------------------------------------------------------------------------------------
// Formatting

std::string fmt(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

// Permittivities: 2 decimals below 10, 1 above, 0 above 100.
std::string fmt_eps(double v) {
  if (!std::isfinite(v)) return "inf";
  return fmt(v, v < 10 ? 2 : (v < 100 ? 1 : 0));
}

std::string fmt_range(const value_range& r, int decimals = -1) {
  auto one = [&](double x) { return decimals < 0 ? fmt_eps(x) : fmt(x, decimals); };
  if (std::abs(r.hi - r.lo) <= 1e-12 * std::max(1.0, std::abs(r.lo))) return one(r.lo);
  return one(r.lo) + "\xE2\x80\x93" + one(r.hi);  // en dash
}

std::string fmt_sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

// "Porcelain" at a sentence start → "porcelain"; "PTFE", "ABS", "Zirconia (ZrO2)" keep acronyms.
std::string display_name(const std::string& s) {
  if (s.size() >= 2 && s[0] >= 'A' && s[0] <= 'Z' && s[1] >= 'a' && s[1] <= 'z') {
    std::string out = s;
    out[0] = static_cast<char>(out[0] - 'A' + 'a');
    return out;
  }
  return s;
}

// At most n bytes, cut at a UTF-8 boundary.
std::string shorten_utf8(const std::string& s, std::size_t n) {
  if (s.size() <= n) return s;
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;
  return s.substr(0, n) + "...";
}

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) out += sep;
    out += v[i];
  }
  return out;
}

// ------------------------------------------------------------------------------------------
// The measurement in Γ_f space

struct measured_gamma {
  bool valid = false;
  double g = 0;
  double s_lo = 0.02, s_hi = 0.02;  // one-sided 1σ widths
  bool from_permittivity = false;
};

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

// The measurement as a split normal (fact_index.hpp, shared with the store's fact index).
detail::split_normal dist(const measured_gamma& m) { return {m.g, m.s_lo, m.s_hi}; }
double meas_pdf(const measured_gamma& m, double x) { return dist(m).pdf(x); }
double interval_likelihood(const measured_gamma& m, double a, double b) { return dist(m).interval_likelihood(a, b); }
double interval_z(const measured_gamma& m, double a, double b) { return dist(m).interval_z(a, b); }

// ------------------------------------------------------------------------------------------
// Hypotheses

// What a bulk fact predicts for Γ at incidence psi: fact_index.hpp predicted_gamma (the same
// mapping ranks chunks in the store's fact index).
using detail::gamma_interval;
using detail::predicted_gamma;

struct candidate_model {
  std::string key;
  std::string name;
  std::string category;
  std::vector<std::size_t> facts;  // bulk facts (indices)
  // best bulk fact
  double likelihood = 0;
  double z = 1e9;
  std::size_t best_fact = 0;
  gamma_interval best_gamma;
  bool has_bulk = false;
  bool conductor = false;
  bool uncertain = false;
  bool name_from_table = false;
  // posterior (bulk + containers of this material)
  double posterior = 0;
  double posterior_bulk = 0;
};

struct container_model {
  std::size_t fact = 0;          // the container row
  std::string name;              // "porcelain cup"
  std::string category;
  std::string wall_name;         // "porcelain"
  int wall_candidate = -1;       // index into candidates, or -1 (category-level permittivity)
  value_range eps{0, 0};
  value_range wall_mm{0, 0};     // thickness range used
  double tan_delta = 0.01;
  bool conductor = false;
  double gamma_min = 1, gamma_max = 0;
  double likelihood = 0;
  double z = 1e9;
  double posterior = 0;
};

// Majority category of a candidate's facts (ignoring empty).
std::string majority_category(const std::vector<material_fact>& facts, const std::vector<std::size_t>& idx) {
  std::map<std::string, int> count;
  for (auto i : idx)
    if (!facts[i].category.empty()) count[facts[i].category] += facts[i].from_table ? 2 : 1;
  std::string best;
  int n = 0;
  for (const auto& [c, k] : count)
    if (k > n) {
      best = c;
      n = k;
    }
  return best;
}

// The hint in the units the documents use (cm, mm).
struct hint_cm {
  std::string shape;
  double diameter_cm = 0, height_cm = 0;
  bool cylinder = false;        // a cylinder with both dimensions
  std::optional<bool> hollow;   // see rag::geometry_hint
  std::optional<double> wall_mm;
  const geometry_hint* g = nullptr;
};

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

std::string describe_geometry(const hint_cm& h) {
  if (h.shape.empty()) return "no geometry hint";
  if (h.shape == "cylinder" && h.cylinder)
    return "a cylinder " + fmt(h.diameter_cm, 1) + " cm across and " + fmt(h.height_cm, 1) + " cm tall";
  if (h.shape == "sphere") return "a sphere " + fmt(h.diameter_cm, 1) + " cm across";
  if (h.shape == "box")
    return "a box " + fmt(100 * h.g->width_m, 1) + " \xC3\x97 " + fmt(100 * h.g->height_m, 1) + " \xC3\x97 " +
           fmt(100 * h.g->depth_m, 1) + " cm";
  if (h.shape == "plate") return "a plate " + fmt(h.diameter_cm, 1) + " \xC3\x97 " + fmt(h.height_cm, 1) + " cm";
  return "a " + h.shape;
}

bool size_matches(const std::optional<value_range>& r, double v) {
  if (!r) return true;  // the row does not say
  if (v <= 0) return false;
  return v >= r->lo * 0.85 && v <= r->hi * 1.15;
}

// Γ values a wall of this material can show: slab reflection over thickness and band.
void evaluate_container(container_model& c, const measured_gamma& mg, const value_range& wall_mm) {
  if (c.conductor) {
    c.gamma_min = conductor_gamma_lo;
    c.gamma_max = 1.0;
    c.likelihood = interval_likelihood(mg, conductor_gamma_lo, 1.0);
    c.z = interval_z(mg, conductor_gamma_lo, 1.0);
    return;
  }
  constexpr int n_d = 40;
  constexpr double freqs_hz[] = {60.5e9, 61.5e9, 62.5e9};
  const double eps_samples[] = {c.eps.lo, c.eps.mid(), c.eps.hi};
  double sum = 0;
  int n = 0;
  c.gamma_min = 1;
  c.gamma_max = 0;
  c.z = 1e9;
  for (double e : eps_samples) {
    const cdouble eps(std::max(1.0, e), -c.tan_delta * e);
    for (int i = 0; i < n_d; ++i) {
      const double d_mm = wall_mm.lo + (wall_mm.hi - wall_mm.lo) * (i + 0.5) / n_d;
      double rho = 0;
      for (double f : freqs_hz) rho += physics::slab_power_reflection(eps, d_mm * 1e-3, f);
      const double g = std::sqrt(rho / 3.0);
      c.gamma_min = std::min(c.gamma_min, g);
      c.gamma_max = std::max(c.gamma_max, g);
      sum += meas_pdf(mg, g);
      ++n;
    }
  }
  // widen each sample by the measurement only (the sample spread already covers the wall)
  c.likelihood = n ? sum / n : 0;
  c.z = interval_z(mg, c.gamma_min, c.gamma_max);
}

// ------------------------------------------------------------------------------------------
// Output helpers

struct quality {
  double factor = 1.0;
  std::vector<std::string> notes;
};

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

// "gives porcelain ε′ 5–7", "lists aluminium as a conductor".
std::string fact_statement(const std::string& name, const material_fact& f) {
  if (f.conductor && !f.eps && !f.apparent) {
    std::string s = "lists " + name + " as a conductor";
    if (f.rho) s += " (\xCF\x81 " + fmt_range(*f.rho, 4) + ")";
    return s;
  }
  std::string s = "gives " + name + " ";
  if (f.apparent) {
    s += "an apparent \xCE\xB5_r of " + fmt_range(*f.apparent);
    if (f.eps) s += " (\xCE\xB5\xE2\x80\xB2 " + fmt_range(*f.eps) + ")";
    return s;
  }
  if (f.eps) {
    s += "\xCE\xB5\xE2\x80\xB2 " + fmt_range(*f.eps);
    if (f.eps_imag) s += ", \xCE\xB5\xE2\x80\xB3 " + fmt_range(*f.eps_imag, -1);
    else if (f.tan_delta)
      s += ", tan \xCE\xB4 " + fmt_sci(f.tan_delta->lo) +
           (f.tan_delta->hi != f.tan_delta->lo ? "\xE2\x80\x93" + fmt_sci(f.tan_delta->hi) : "");
    return s;
  }
  if (f.rho) return s + "a half-space \xCF\x81 of " + fmt_range(*f.rho, 3);
  return s + "category " + f.category;
}

std::string fit_words(double z, const gamma_interval& gi, const measured_gamma& mg) {
  if (z <= 0) return "overlaps the measured interval";
  const std::string side = gi.hi < mg.g ? "below" : "above";
  return fmt(z, 1) + " \xCF\x83 " + side + " the measured value";
}

}  // namespace

// ------------------------------------------------------------------------------------------

identification builtin_identify(const measurement& m, std::span<const hit> hits, bool rag) {
  identification id;
  id.backend = "builtin";
  id.rag = rag;

  const hint_cm hint = hint_of(m);
  // Incidence for the Fresnel comparison: spheres and cylinders face the radar with their
  // specular point (ψ = 0); plates and boxes at the reported incidence (conventions.md §4).
  const double psi = (hint.shape == "cylinder" || hint.shape == "sphere") ? 0.0 : m.incidence_deg * deg;
  const measured_gamma mg = gamma_of(m, psi);
  const quality q = assess_quality(m, hint);

  int step_no = 0;
  auto step = [&](const std::string& s) { id.reasoning.push_back(std::to_string(++step_no) + ". " + s); };

  step(measurement_step(m, mg, hint));
  if (!q.notes.empty()) step("Quality: " + join(q.notes, "; ") + ": confidence lowered.");

  std::vector<material_fact> facts;
  if (rag) facts = detail::extract_facts(hits);

  // ---------------- physics only (no RAG, nothing retrieved, or nothing usable)
  bool any_usable = false;
  for (const auto& f : facts)
    if (!f.thin_wall_example && (f.has_dielectric_value() || f.conductor)) any_usable = true;

  auto physics_only = [&](const std::string& why) {
    if (m.conductor_like) {
      id.material = "metal";
      id.category = "metal";
      const double glo = m.fresnel_coefficient && m.fresnel_coefficient->lo ? *m.fresnel_coefficient->lo : mg.g;
      const double strength = std::clamp((glo - 0.72) / (0.99 - 0.72), 0.0, 1.0);
      id.confidence = std::min(0.95, (0.5 + 0.45 * strength) * q.factor);
      step("\xCE\x93_f \xE2\x89\xA5 0.85 (conductor-like): the target reflects more than any dielectric "
           "(water stops at |\xCE\x93| \xE2\x89\x88 0.69), so it is a conductor, i.e. a metal. " + why);
      step("Which metal cannot be told from reflection alone: every metal reflects more than 99 %.");
      id.candidates.push_back({"metal", "metal", id.confidence});
      step("Answer: metal (category metal), confidence " + fmt(id.confidence, 2) + ".");
      return;
    }
    id.material = "unknown dielectric";
    id.category = "unknown";
    id.confidence = 0.0;
    if (mg.valid)
      step("\xCE\x93_f " + fmt(mg.g, 3) + " < 0.85 and not conductor-like: a dielectric, not a conductor.");
    else
      step("No reflectivity was measured: neither a conductor nor a dielectric can be established.");
    step("Physics alone can tell a conductor from a dielectric but cannot name a dielectric: that needs "
         "documented permittivities. " + why);
    step("Answer: unknown dielectric (category unknown).");
  };

  if (!rag) {
    physics_only("No knowledge base was used (RAG off).");
    return id;
  }
  if (hits.empty()) {
    id.warnings.push_back("no chunks were retrieved: answered from physics alone");
    physics_only("No chunk was retrieved from the knowledge base.");
    return id;
  }
  if (!any_usable) {
    step("Read the " + std::to_string(hits.size()) + " retrieved chunks: none states a permittivity, "
         "reflection coefficient or conductor fact for a named material.");
    physics_only("");
    return id;
  }

  // ---------------- candidates from the facts
  std::vector<candidate_model> cands;
  std::map<std::string, std::size_t> by_key;
  std::vector<std::size_t> container_rows;
  std::set<std::size_t> hits_with_facts;
  std::map<std::string, std::string> category_of_key;  // category-only statements
  for (std::size_t i = 0; i < facts.size(); ++i) {
    const auto& f = facts[i];
    if (f.thin_wall_example) continue;
    if (f.is_container()) {
      container_rows.push_back(i);
      hits_with_facts.insert(f.hit);
      continue;
    }
    if (!f.has_dielectric_value() && !f.conductor) {
      if (!f.category.empty()) category_of_key.emplace(f.key, f.category);
      continue;
    }
    hits_with_facts.insert(f.hit);
    auto [it, inserted] = by_key.emplace(f.key, cands.size());
    if (inserted) {
      candidate_model c;
      c.key = f.key;
      c.name = display_name(f.material);
      cands.push_back(std::move(c));
    }
    auto& c = cands[it->second];
    if (f.from_table && !c.name_from_table) {  // table rows name materials more carefully
      c.name = display_name(f.material);
      c.name_from_table = true;
    }
    c.facts.push_back(i);
  }
  for (auto& c : cands) {
    c.category = majority_category(facts, c.facts);
    if (c.category.empty()) {
      if (auto it = category_of_key.find(c.key); it != category_of_key.end()) c.category = it->second;
    }
    if (c.category.empty()) c.category = "unknown";
  }

  {
    std::vector<std::string> ids;
    for (auto h : hits_with_facts) ids.push_back(std::to_string(hits[h].chunk.id));
    const auto plural = [](std::size_t n, const char* one, const char* many) {
      return std::to_string(n) + " " + (n == 1 ? one : many);
    };
    step("Read " + plural(facts.size(), "fact", "facts") + " (" + plural(cands.size(), "material", "materials") +
         (container_rows.empty() ? std::string()
                                 : ", " + plural(container_rows.size(), "container type", "container types")) +
         ") from " + std::to_string(hits_with_facts.size()) + " of " + std::to_string(hits.size()) +
         " retrieved chunks [" + join(ids, ", ") + "].");
  }

  if (!mg.valid && !m.conductor_like) {
    physics_only("The measurement has no Fresnel coefficient or permittivity to compare with the documents.");
    return id;
  }

  // Conductor-like with no conductor in the documents: physics decides.
  const bool any_conductor =
      std::any_of(cands.begin(), cands.end(),
                  [&](const candidate_model& c) {
                    return std::any_of(c.facts.begin(), c.facts.end(), [&](std::size_t i) { return facts[i].conductor; });
                  }) ||
      (hint.cylinder && std::any_of(container_rows.begin(), container_rows.end(), [&](std::size_t i) {
         return facts[i].conductor && size_matches(facts[i].diameter_cm, hint.diameter_cm) &&
                size_matches(facts[i].height_cm, hint.height_cm);
       }));
  if (m.conductor_like && !any_conductor) {
    id.warnings.push_back("conductor-like target but no retrieved chunk names a conductor");
    physics_only("No retrieved chunk names a conductor, so the specific metal is not documented.");
    id.confidence *= 0.8;
    id.candidates.front().score = id.confidence;
    id.reasoning.back() = std::to_string(step_no) + ". Answer: metal (category metal), confidence " +
                          fmt(id.confidence, 2) + ".";
    return id;
  }

  // Measurement used for conductors when only the flag is known.
  measured_gamma mgx = mg;
  if (!mgx.valid && m.conductor_like) {
    mgx.valid = true;
    mgx.g = 0.95;
    mgx.s_lo = 0.1;
    mgx.s_hi = 0.05;
  }

  // ---------------- bulk likelihoods
  for (auto& c : cands) {
    for (auto i : c.facts) {
      const auto& f = facts[i];
      auto gi = predicted_gamma(f, psi);
      if (!gi) continue;
      const double L = interval_likelihood(mgx, gi->lo, gi->hi);
      const double z = interval_z(mgx, gi->lo, gi->hi);
      if (!c.has_bulk || L > c.likelihood) {
        c.likelihood = L;
        c.z = z;
        c.best_fact = i;
        c.best_gamma = *gi;
        c.has_bulk = true;
      }
      if (f.conductor) c.conductor = true;
    }
    c.uncertain = c.has_bulk && facts[c.best_fact].uncertain;
  }

  // ---------------- container hypotheses (thin walls)
  std::vector<container_model> conts;
  if (hint.cylinder && hint.hollow.value_or(true)) {
    for (auto i : container_rows) {
      const auto& row = facts[i];
      if (!size_matches(row.diameter_cm, hint.diameter_cm) || !size_matches(row.height_cm, hint.height_cm)) continue;
      container_model cm;
      cm.fact = i;
      cm.name = display_name(row.material);
      cm.category = row.category.empty() ? "unknown" : row.category;
      cm.wall_name = display_name(row.wall_material.empty() ? row.material : row.wall_material);
      cm.conductor = false;
      const std::string wkey = detail::material_key(cm.wall_name);
      // The wall material's documented permittivity: same key, or one key containing the other.
      int best = -1;
      for (std::size_t k = 0; k < cands.size(); ++k) {
        const auto& ck = cands[k].key;
        const bool same = ck == wkey;
        const bool related = !same && !wkey.empty() && (ck.find(wkey) != std::string::npos || wkey.find(ck) != std::string::npos);
        if (same || (related && best < 0)) best = static_cast<int>(k);
        if (same) break;
      }
      cm.wall_candidate = best;
      if (row.conductor || (!row.eps && best >= 0 && cands[static_cast<std::size_t>(best)].conductor))
        cm.conductor = true;
      if (!cm.conductor && row.eps) {
        // The container row states its wall's permittivity itself.
        cm.eps = *row.eps;
        if (row.tan_delta) cm.tan_delta = row.tan_delta->mid();
        else if (row.eps_imag && row.eps->mid() > 0) cm.tan_delta = row.eps_imag->mid() / row.eps->mid();
      } else if (!cm.conductor) {
        // Bulk ε′ envelope and loss of the wall material (or of its category when not documented).
        std::vector<std::size_t> src;
        if (best >= 0) src = cands[static_cast<std::size_t>(best)].facts;
        else
          for (const auto& c : cands)
            if (c.category == cm.category) src.insert(src.end(), c.facts.begin(), c.facts.end());
        double lo = 1e9, hi = 0;
        std::vector<double> tans;
        for (auto fi : src) {
          const auto& f = facts[fi];
          if (!f.eps || f.apparent) continue;
          lo = std::min(lo, f.eps->lo);
          hi = std::max(hi, f.eps->hi);
          if (f.tan_delta) tans.push_back(f.tan_delta->mid());
          else if (f.eps_imag && f.eps->mid() > 0) tans.push_back(f.eps_imag->mid() / f.eps->mid());
        }
        if (hi <= 0) continue;  // no permittivity for this wall: cannot model it
        if (best < 0) {         // category-level: use the median rather than the whole envelope
          std::vector<double> mids;
          for (auto fi : src)
            if (facts[fi].eps && !facts[fi].apparent) mids.push_back(facts[fi].eps->mid());
          std::sort(mids.begin(), mids.end());
          const double med = mids[mids.size() / 2];
          lo = hi = med;
        }
        cm.eps = {lo, hi};
        if (!tans.empty()) {
          std::sort(tans.begin(), tans.end());
          cm.tan_delta = tans[tans.size() / 2];
        }
      }
      // A stated wall thickness (±10 %) replaces the documented range.
      const value_range wall = hint.wall_mm ? value_range{*hint.wall_mm * 0.9, *hint.wall_mm * 1.1} : *row.wall_mm;
      cm.wall_mm = wall;
      evaluate_container(cm, mgx, wall);
      conts.push_back(std::move(cm));
    }
  }

  // ---------------- posterior
  // A hint that says "hollow" leaves the solid-body hypotheses a small share (the wall may be
  // thick enough to act as a half-space); "solid" removes the containers above.
  const double bulk_weight = (hint.hollow.value_or(false) && !conts.empty()) ? 0.1 : 1.0;
  double total = 0;
  for (auto& c : cands) {
    c.posterior_bulk = c.has_bulk ? bulk_weight * c.likelihood : 0.0;
    total += c.posterior_bulk;
  }
  for (auto& cm : conts) {
    cm.posterior = container_row_prior * cm.likelihood;
    total += cm.posterior;
  }
  // Open world: a material no retrieved chunk describes, with the prior of a few documented ones
  // and a flat likelihood over Γ_f ∈ [0, 1]. It keeps a lone or weak match from looking certain.
  const double undocumented = undocumented_prior * 1.0;
  total += undocumented;
  double best_z = 1e9;
  for (const auto& c : cands)
    if (c.has_bulk) best_z = std::min(best_z, c.z);
  for (const auto& cm : conts) best_z = std::min(best_z, cm.z);

  // Per material: bulk + its containers. Containers whose wall is not a documented candidate are
  // their own entries (named by the wall material).
  struct scored {
    std::string name, category;
    double score = 0;
    int cand = -1;
    std::vector<std::size_t> conts;
  };
  std::vector<scored> table;
  std::map<std::string, std::size_t> table_index;
  auto entry = [&](const std::string& key, const std::string& name, const std::string& cat) -> scored& {
    auto [it, ins] = table_index.emplace(key, table.size());
    if (ins) table.push_back({name, cat, 0.0, -1, {}});
    return table[it->second];
  };
  for (std::size_t k = 0; k < cands.size(); ++k) {
    auto& e = entry(cands[k].key, cands[k].name, cands[k].category);
    e.cand = static_cast<int>(k);
    e.score += total > 0 ? cands[k].posterior_bulk / total : 0.0;
  }
  for (std::size_t k = 0; k < conts.size(); ++k) {
    const auto& cm = conts[k];
    const std::string key = cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].key
                                                   : detail::material_key(cm.wall_name);
    const std::string cat =
        cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].category : cm.category;
    auto& e = entry(key, cm.wall_candidate >= 0 ? cands[static_cast<std::size_t>(cm.wall_candidate)].name : cm.wall_name,
                    cat == "unknown" ? cm.category : cat);
    e.score += total > 0 ? cm.posterior / total : 0.0;
    e.conts.push_back(k);
  }
  table.push_back({"undocumented material", "unknown", total > 0 ? undocumented / total : 1.0, -1, {}});
  const std::string undocumented_name = table.back().name;
  std::stable_sort(table.begin(), table.end(), [](const scored& a, const scored& b) { return a.score > b.score; });

  std::map<std::string, double> by_category;
  for (const auto& e : table) by_category[e.category] += e.score;
  // The answer is the single best-supported material (and its category); the category masses are
  // reported beside it and set the confidence. Summing first would favour whichever category a
  // knowledge base happens to list most variants of.
  const std::string best_cat = table.front().category;
  const double best_cat_p = by_category[best_cat];

  // Citations: in order of first use.
  std::vector<std::size_t> cited_hits;
  auto cite = [&](std::size_t h) {
    if (std::find(cited_hits.begin(), cited_hits.end(), h) == cited_hits.end()) cited_hits.push_back(h);
    return "[chunk " + std::to_string(hits[h].chunk.id) + "]";
  };

  // ---------------- steps: what the physics says first
  if (m.conductor_like) {
    step("\xCE\x93_f \xE2\x89\xA5 0.85 (conductor-like): more than any dielectric reflects, so a conductor; "
         "\xCE\xB5_r is not defined and is not used.");
  } else {
    step("\xCE\x93_f " + fmt(mg.g, 3) + " < 0.85: a dielectric. Each documented material is compared as the "
         "\xCE\x93_f its permittivity and loss produce, so lossy ones (water) count with their apparent "
         "permittivity.");
  }

  // Bulk matches: the three best bulk candidates.
  {
    std::vector<std::size_t> order(cands.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return cands[a].posterior_bulk > cands[b].posterior_bulk;
    });
    const bool any_container_fits =
        std::any_of(conts.begin(), conts.end(), [](const container_model& cm) { return cm.z <= 1.0; });
    int shown = 0;
    for (auto k : order) {
      const auto& c = cands[k];
      if (!c.has_bulk || shown >= 3) break;
      // Show what fits; when nothing does, show the nearest one so the reader sees the gap.
      if (c.z > z_unknown && (shown > 0 || any_container_fits)) break;
      const auto& f = facts[c.best_fact];
      std::string s = cite(f.hit) + " " + fact_statement(c.name, f) + " (" + c.category +
                      (f.uncertain ? "; marked uncertain" : "") + "); a thick body of it gives \xCE\x93_f " +
                      fmt(c.best_gamma.lo, 3) +
                      (c.best_gamma.hi - c.best_gamma.lo > 5e-4 ? "\xE2\x80\x93" + fmt(c.best_gamma.hi, 3) : "") +
                      ": " + fit_words(c.z, c.best_gamma, mgx) + ".";
      step(s);
      ++shown;
    }
  }

  // Thin-wall step.
  if (!conts.empty()) {
    std::vector<std::string> names, fits, misfits;
    std::set<std::size_t> rows_hits;
    for (const auto& cm : conts) {
      names.push_back(cm.name);
      rows_hits.insert(facts[cm.fact].hit);
    }
    std::string where;
    for (auto h : rows_hits) where += (where.empty() ? "" : ", ") + cite(h);
    for (const auto& cm : conts) {
      std::string w = cm.wall_name + " walls " + fmt_range(cm.wall_mm, 1) + " mm";
      if (cm.conductor) w = cm.wall_name + " (conductor)";
      const std::string rng = "\xCE\x93_f " + fmt(cm.gamma_min, 2) + "\xE2\x80\x93" + fmt(cm.gamma_max, 2);
      if (cm.z <= 1.0) fits.push_back(w + " (" + rng + ")");
      else misfits.push_back(w + " (" + rng + ")");
    }
    std::string s = "The geometry is " + describe_geometry(hint) + ", the size of " + join(names, ", ") +
                    " " + where + ".";
    if (m.conductor_like) {
      s += fits.empty() ? " None of them is a metal container."
                        : " Of these, a metal one explains a conductor: " + join(fits, "; ") + ".";
    } else {
      s += " If it is one of these thin-walled containers, the reading is the wall's slab resonance rather than "
           "the bulk permittivity.";
      if (!fits.empty()) s += " Walls that can produce the measured \xCE\x93_f: " + join(fits, "; ") + ".";
      if (!misfits.empty()) s += " Walls that cannot: " + join(misfits, "; ") + ".";
    }
    step(s);
  } else if (hint.cylinder && !container_rows.empty()) {
    step("The geometry is " + describe_geometry(hint) +
         "; no documented container has that size, so it is treated as a solid body.");
  } else if (hint.cylinder) {
    step("The geometry is " + describe_geometry(hint) +
         "; if it is a thin-walled container its reading may be a wall resonance rather than the bulk "
         "permittivity (no retrieved chunk describes containers of this size).");
  }

  // ---------------- decision
  const bool no_fit = best_z > z_unknown;
  const scored* top_of_best_cat = nullptr;
  for (const auto& e : table)
    if (e.category == best_cat) {
      top_of_best_cat = &e;
      break;
    }
  const bool undocumented_wins = top_of_best_cat && top_of_best_cat->name == undocumented_name;
  if (no_fit || table.empty() || undocumented_wins) {
    id.material = "unknown";
    id.category = "unknown";
    id.confidence = 0.0;
    std::string nearest;
    for (const auto& c : cands)
      if (c.has_bulk && (nearest.empty() || c.z < best_z + 1e-9)) nearest = c.name;
    const std::string eps_words =
        mg.valid && !m.conductor_like ? "; the measurement is a dielectric with \xCE\xB5_app \xE2\x89\x88 " +
                                            fmt_eps(physics::lossless_permittivity(mg.g, 0)) +
                                            " that the retrieved documents do not describe"
                                      : "";
    if (no_fit || table.empty())
      step("No documented material comes within " + fmt(z_unknown, 1) + " \xCF\x83 of the measurement" +
           (nearest.empty() ? "" : " (nearest: " + nearest + ", " + fmt(best_z, 1) + " \xCF\x83)") + eps_words + ".");
    else
      step("The documented candidates fit only weakly or only as broad ranges: a material the retrieved documents do "
           "not describe is the most probable explanation (" + fmt(top_of_best_cat->score, 2) + ")" + eps_words + ".");
    step("Answer: unknown (category unknown).");
  } else {
    // best entry in the best category
    const scored* best = nullptr;
    const scored* runner = nullptr;
    for (const auto& e : table) {
      if (e.category == best_cat && !best) best = &e;
      else if (!runner && e.category != best_cat && e.score > 0 && e.name != undocumented_name) runner = &e;
    }
    if (!best) best = &table.front();
    // Metals all reflect alike: several equally good metals → the generic answer.
    std::string material = best->name;
    if (best_cat == "metal") {
      std::vector<std::string> metals;
      for (const auto& e : table)
        if (e.category == "metal" && e.score >= 0.5 * best->score) metals.push_back(e.name);
      if (metals.size() > 1) {
        material = "metal";
        step("All documented metals fit equally (" + join(metals, ", ") +
             "): every metal reflects more than 99 %, so the radar cannot tell which one.");
      }
    }
    id.material = material;
    id.category = best_cat;

    // Confidence
    const double p_cat = std::clamp(best_cat_p, 0.0, 1.0);
    double best_entry_z = 1e9;
    bool best_uncertain = false;
    if (best->cand >= 0) {
      best_entry_z = cands[static_cast<std::size_t>(best->cand)].z;
      best_uncertain = cands[static_cast<std::size_t>(best->cand)].uncertain;
    }
    double cont_mass = 0;
    for (auto k : best->conts) best_entry_z = std::min(best_entry_z, conts[k].z);
    for (const auto& cm : conts) cont_mass += total > 0 ? cm.posterior / total : 0;
    const double fit = best_entry_z <= 1.0 ? 1.0 : std::exp(-0.5 * (best_entry_z - 1.0) * (best_entry_z - 1.0));
    double conf = p_cat * fit * q.factor;
    if (best_uncertain) conf *= 0.9;
    if (cont_mass > 0.5) conf *= 0.85;  // thin walls: the permittivity is not conclusive
    id.confidence = std::clamp(conf, 0.0, 0.95);

    // Candidates: best first, up to six entries with a non-negligible score.
    for (const auto& e : table) {
      if (id.candidates.size() >= 6) break;
      if (e.score < 1e-4 && !id.candidates.empty()) break;
      id.candidates.push_back({e.name, e.category, e.score});
    }
    if (material == "metal" && (id.candidates.empty() || id.candidates.front().material != "metal"))
      id.candidates.insert(id.candidates.begin(), candidate{"metal", "metal", p_cat});

    // How the categories compare.
    std::vector<std::pair<double, std::string>> cats;
    for (const auto& [c, p] : by_category) cats.emplace_back(p, c);
    std::sort(cats.rbegin(), cats.rend());
    std::string cat_line;
    for (std::size_t i = 0; i < cats.size() && i < 4; ++i) {
      if (cats[i].first < 0.005) break;
      cat_line += (cat_line.empty() ? "" : ", ") + (cats[i].second == "unknown" ? std::string("other or undocumented") : cats[i].second) +
                  " " + fmt(cats[i].first, 2);
    }
    std::string s = "Posterior by category: " + cat_line + ".";
    if (runner && runner->score > 0.25 * best->score) {
      s += " " + best->name + " (" + best->category + ") and " + runner->name + " (" + runner->category +
           ") both fit; the measurement does not separate them well";
      if ((best->category == "glass" && runner->category == "ceramic") ||
          (best->category == "ceramic" && runner->category == "glass"))
        s += " (glass and ceramic overlap at 60 GHz)";
      s += ".";
    }
    step(s);
    // The decisive evidence for the answer
    std::string why;
    if (best->cand >= 0 && cands[static_cast<std::size_t>(best->cand)].has_bulk &&
        cands[static_cast<std::size_t>(best->cand)].posterior_bulk / std::max(total, 1e-300) >=
            0.5 * best->score) {
      why = "bulk match " + cite(facts[cands[static_cast<std::size_t>(best->cand)].best_fact].hit);
    } else if (!best->conts.empty()) {
      const auto& cm = conts[best->conts.front()];
      const bool vowel = !cm.name.empty() && std::string_view("aeiouAEIOU").find(cm.name.front()) != std::string_view::npos;
      why = std::string(vowel ? "an " : "a ") + cm.name + (cm.conductor ? " is the documented metal container of that size " : " wall can produce the reading ") +
            cite(facts[cm.fact].hit);
    }
    step("Answer: " + material + " (category " + best_cat + "), confidence " + fmt(id.confidence, 2) +
         (why.empty() ? "" : "; " + why) + ".");
  }

  // Citations
  for (auto h : cited_hits) {
    const auto& ch = hits[h].chunk;
    citation c;
    c.document = ch.document;
    c.chunk_id = ch.id;
    long long evidence_at = -1;  // where in the chunk the first fact used is stated

    // The passage: the heading path and the rows/sentences used from this chunk.
    std::vector<std::string> used;
    for (std::size_t fi = 0; fi < facts.size() && used.size() < 4; ++fi) {
      const auto& f = facts[fi];
      if (f.hit != h || std::find(used.begin(), used.end(), f.evidence) != used.end()) continue;
      bool relevant = std::any_of(conts.begin(), conts.end(), [&](const container_model& cm) { return cm.fact == fi; });
      for (const auto& e : id.candidates)
        if (!f.is_container() && detail::material_key(e.material) == f.key) relevant = true;
      if (relevant) {
        used.push_back(f.evidence);
        if (evidence_at < 0) evidence_at = static_cast<long long>(f.offset);
      }
    }
    // The page of the sentence quoted: that of the first fact used, else of the matched passage.
    if (ch.paged) c.page = evidence_at >= 0 ? page_at(ch.page_start, ch.page_marks, std::size_t(evidence_at)) : hits[h].passage.page;
    std::string text;
    if (used.empty()) {
      text = shorten_utf8(ch.text, 600);  // the chunk already starts with its heading path
    } else {
      text = (ch.heading_path.empty() ? "" : ch.heading_path + ": ") + join(used, " / ");
    }
    c.text = std::move(text);
    id.citations.push_back(std::move(c));
  }
  return id;
}

}  // namespace llmaterial::rag
