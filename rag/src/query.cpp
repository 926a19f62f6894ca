// The retrieval query built from a measurement (reasoner.hpp build_query).
//
// Short on purpose: the retrievers (BM25 and the hashed n-gram embedder, fused by reciprocal rank)
// favour chunks that share many query words, so every generic word ("radar", "coefficient",
// "normalisation") pulls explanatory chunks ahead of the tables the reasoner needs. The query
// therefore says (1) the permittivity with its interval and the reflection regime(s) the interval
// touches — physics words ("low permittivity, weak reflection") that the documents' table headings
// also use —, (2) the Fresnel coefficient, (3) the shape and size, flagged as a possible container
// for cup- or bottle-sized cylinders, and (4) only the quality flags that signal a problem. Which
// words appear depends on the measurement, never on a list of materials.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>

#include "llmaterial/rag/reasoner.hpp"
#include "llmaterial/physics/reflection.hpp"

namespace llmaterial::rag {

namespace {

std::string fmt(double v, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

std::string fmt_eps(double v) { return fmt(v, v < 10 ? 2 : 1); }

std::string interval(const measured_value& v, int decimals, bool eps) {
  auto f = [&](double x) { return eps ? fmt_eps(x) : fmt(x, decimals); };
  std::string s = f(v.value);
  if (v.lo || v.hi)
    s += " (" + (v.lo ? f(*v.lo) : std::string("?")) + " to " + (v.hi ? f(*v.hi) : std::string("open")) + ")";
  return s;
}

double num(const nlohmann::json& g, const char* k) {
  return g.is_object() && g.contains(k) && g[k].is_number() ? g[k].get<double>() : 0.0;
}

struct regime {
  double from, to;  // apparent permittivity of a thick body
  const char* words;
};

// The same bands as kb_docs/10-material-index.md and 08-reasoning-from-parameters-to-material.md.
constexpr regime regimes[] = {
    {0.0, 1.7, "very low permittivity, nearly transparent"},
    {1.7, 3.5, "low permittivity, weak reflection"},
    {3.5, 8.0, "moderate permittivity, medium reflection"},
    {8.0, 15.0, "high permittivity, strong reflection"},
    {15.0, 1e300, "very high apparent permittivity, strong reflection, lossy"},
};

}  // namespace

std::string build_query(const measurement& m) {
  std::string q;
  auto add = [&](const std::string& s) {
    if (s.empty()) return;
    if (!q.empty()) q += "; ";
    q += s;
  };

  const bool have_eps = m.relative_permittivity && std::isfinite(m.relative_permittivity->value);
  if (m.conductor_like) {
    std::string s = "conductor, metal, perfect reflection";
    if (m.fresnel_coefficient) s += ": Fresnel coefficient " + interval(*m.fresnel_coefficient, 3, false);
    add(s + ", relative permittivity not defined");
  } else if (have_eps) {
    const auto& v = *m.relative_permittivity;
    const double lo = v.lo.value_or(v.value), hi = v.hi.value_or(1e300);
    std::string words;
    for (const auto& r : regimes)
      if (hi >= r.from && lo < r.to) words += (words.empty() ? "" : "; ") + std::string(r.words);
    add("relative permittivity " + interval(v, 2, true) + ": " + words);
    if (m.fresnel_coefficient) add("Fresnel coefficient " + fmt(m.fresnel_coefficient->value, 3));
  } else if (m.fresnel_coefficient) {
    add("dielectric, Fresnel reflection coefficient " + interval(*m.fresnel_coefficient, 3, false));
  } else {
    add("material identification without a reflectivity measurement");
  }

  // Geometry
  const geometry_hint& g = m.geometry;
  if (g.shape == "cylinder") {
    const double d = 200 * g.radius_m, h = 100 * g.height_m;
    std::string s = "cylinder " + fmt(d, 1) + " cm diameter, " + fmt(h, 1) + " cm tall";
    if (g.hollow) s += *g.hollow ? ", hollow container, thin wall" : ", solid body";
    else if (d > 0 && d <= 15 && h <= 40) s += ", cup or bottle size";
    add(s);
  } else if (g.shape == "box") {
    add("box " + fmt(100 * g.width_m, 1) + " x " + fmt(100 * g.height_m, 1) + " x " + fmt(100 * g.depth_m, 1) +
        " cm, solid body");
  } else if (g.shape == "plate") {
    add("flat plate " + fmt(100 * g.width_m, 1) + " x " + fmt(100 * g.height_m, 1) + " cm, solid body");
  } else if (g.shape == "sphere") {
    add("sphere " + fmt(200 * g.radius_m, 1) + " cm diameter");
  }

  // Only the flags that signal a problem add words.
  if (m.normalization == "prca") add("no geometry: PRCA normalisation, low confidence");
  if (!m.calibrated && m.normalization != "reference") add("not calibrated");
  if (m.low_snr) add("low SNR");
  if (m.adc_clipping) add("ADC clipping");
  if (m.fov_edge) add("target at the field-of-view edge");
  if (m.incidence_outside_model) add("incidence outside the Fresnel model (" + fmt(m.incidence_deg, 0) + " deg)");
  if (m.velocity_mps && std::abs(m.velocity_mps->value) > 0.05)
    add("moving target, radial velocity " + fmt(m.velocity_mps->value, 2) + " m/s");
  return q;
}

std::optional<reflection_target> reflection_target_of(const measurement& m) {
  constexpr double model_floor = 0.03, pi = 3.14159265358979323846;
  if (m.conductor_like) return reflection_target{1.0, model_floor, model_floor};
  if (!m.fresnel_coefficient) return std::nullopt;
  const measured_value& g = *m.fresnel_coefficient;
  if (!std::isfinite(g.value) || g.value <= 0) return std::nullopt;
  const double v = std::min(g.value, 1.0);
  double lo = std::max(0.0, v - std::max(g.lo ? v - *g.lo : 0.0, model_floor * v));
  double hi = std::min(1.0, v + (g.hi ? std::max(*g.hi - v, model_floor * v) : 1.0));
  // Normal-incidence equivalent: Γ at ψ → ε (eq. 15) → Γ at 0 (eq. 16). Monotonic, so the
  // interval maps end to end.
  const double psi = std::clamp(m.incidence_deg, 0.0, 89.0) * pi / 180.0;
  double value = v;
  if (psi > 0) {
    auto normal = [&](double x) {
      if (x >= 1) return 1.0;
      return physics::reflection_magnitude(physics::cdouble(physics::lossless_permittivity(x, psi), 0.0), 0.0);
    };
    value = normal(v);
    lo = normal(lo);
    hi = normal(hi);
  }
  return reflection_target{value, std::max(value - lo, 1e-3), std::max(hi - value, 1e-3)};
}

}  // namespace llmaterial::rag
