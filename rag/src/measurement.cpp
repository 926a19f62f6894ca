// measurement.hpp: reading the analysis JSON of `analyze --json` (conventions.md §6).
#include "llmaterial/rag/measurement.hpp"

#include <cmath>

namespace llmaterial::rag {

namespace {

const nlohmann::json* member(const nlohmann::json& obj, const char* key) {
  if (!obj.is_object()) return nullptr;
  auto it = obj.find(key);
  if (it == obj.end()) return nullptr;
  return &*it;
}

std::optional<double> finite_number(const nlohmann::json* v) {
  if (!v || !v->is_number()) return std::nullopt;
  const double d = v->get<double>();
  if (!std::isfinite(d)) return std::nullopt;
  return d;
}

std::optional<measured_value> read_value(const nlohmann::json& params, const nlohmann::json& unc, const char* key) {
  auto v = finite_number(member(params, key));
  if (!v) return std::nullopt;
  measured_value out;
  out.value = *v;
  if (const auto* u = member(unc, key); u && u->is_array() && u->size() == 2) {
    out.lo = finite_number(&(*u)[0]);
    out.hi = finite_number(&(*u)[1]);  // null = unbounded above
  }
  return out;
}

bool read_bool(const nlohmann::json& flags, const char* key, bool fallback) {
  const auto* v = member(flags, key);
  return v && v->is_boolean() ? v->get<bool>() : fallback;
}

}  // namespace

geometry_hint geometry_hint_from_json(const nlohmann::json& g) {
  geometry_hint h;
  if (!g.is_object()) return h;
  h.json = g;
  if (const auto* s = member(g, "shape"); s && s->is_string()) h.shape = s->get<std::string>();
  const auto length = [&](const char* key) {
    const auto v = finite_number(member(g, key));
    return v && *v > 0 ? *v : 0.0;
  };
  h.radius_m = length("radius_m");
  h.height_m = length("height_m");
  h.width_m = length("width_m");
  h.depth_m = length("depth_m");
  if (const double t = length("wall_thickness_m"); t > 0 && t < 0.05) h.wall_thickness_m = t;
  if (const auto* v = member(g, "hollow"); v && v->is_boolean()) h.hollow = v->get<bool>();
  if (const auto* v = member(g, "solid"); v && v->is_boolean()) h.hollow = !v->get<bool>();
  if (h.wall_thickness_m && !h.hollow) h.hollow = true;
  return h;
}

measurement measurement_from_analysis_json(const nlohmann::json& analysis) {
  measurement m;
  static const nlohmann::json empty = nlohmann::json::object();
  const auto* p = member(analysis, "parameters");
  const auto* u = member(analysis, "uncertainty");
  const nlohmann::json& params = p && p->is_object() ? *p : empty;
  const nlohmann::json& unc = u && u->is_object() ? *u : empty;

  m.range_m = read_value(params, unc, "range_m");
  m.velocity_mps = read_value(params, unc, "velocity_mps");
  m.angle_deg = read_value(params, unc, "angle_deg");
  m.snr_db = read_value(params, unc, "snr_db");
  m.rcs_m2 = read_value(params, unc, "rcs_m2");
  m.reflection_coefficient = read_value(params, unc, "reflection_coefficient");
  m.fresnel_coefficient = read_value(params, unc, "fresnel_coefficient");
  m.relative_permittivity = read_value(params, unc, "relative_permittivity");

  if (const auto* f = member(analysis, "flags"); f && f->is_object()) {
    if (const auto* n = member(*f, "normalization"); n && n->is_string()) m.normalization = n->get<std::string>();
    m.calibrated = read_bool(*f, "calibrated", m.calibrated);
    m.conductor_like = read_bool(*f, "conductor_like", m.conductor_like);
    m.low_snr = read_bool(*f, "low_snr", m.low_snr);
    m.adc_clipping = read_bool(*f, "adc_clipping", m.adc_clipping);
    m.fov_edge = read_bool(*f, "fov_edge", m.fov_edge);
    m.near_field = read_bool(*f, "near_field", m.near_field);
    m.incidence_outside_model = read_bool(*f, "incidence_outside_model", m.incidence_outside_model);
    m.low_confidence = read_bool(*f, "low_confidence", m.low_confidence);
    if (auto inc = finite_number(member(*f, "incidence_deg"))) m.incidence_deg = *inc;
  }

  // The geometry hint: capture.geometry (as `analyze --json` prints it), or a top-level geometry.
  const nlohmann::json* g = nullptr;
  if (const auto* c = member(analysis, "capture")) g = member(*c, "geometry");
  if (!g || !g->is_object()) g = member(analysis, "geometry");
  if (g && g->is_object()) m.geometry = geometry_hint_from_json(*g);

  if (const auto* n = member(analysis, "notes"); n && n->is_array())
    for (const auto& s : *n)
      if (s.is_string()) m.notes.push_back(s.get<std::string>());
  return m;
}

}  // namespace llmaterial::rag
