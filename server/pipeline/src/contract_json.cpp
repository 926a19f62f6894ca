#include "llmaterial/server/json_shapes.hpp"

#include <cmath>

#include "llmaterial/server/files.hpp"

namespace llmaterial::server {

using nlohmann::json;

namespace {

tl::expected<double, std::string> number_field(const json& j, const char* obj, const char* key) {
  if (!j.contains(key)) return tl::unexpected(std::string(obj) + "." + key + " is missing");
  const auto& v = j.at(key);
  if (!v.is_number()) return tl::unexpected(std::string(obj) + "." + key + " must be a number (got " + v.dump() + ")");
  return v.get<double>();
}

json opt_number(const std::optional<double>& v) {
  if (!v || !std::isfinite(*v)) return nullptr;
  return *v;
}

json interval_json(const dsp::interval& iv) { return json::array({iv.lo, opt_number(iv.hi)}); }

json interval_json(const std::optional<dsp::interval>& iv) {
  if (!iv) return nullptr;
  return interval_json(*iv);
}

}  // namespace

tl::expected<dsp::geometry_hint, std::string> geometry_from_json(const json& j) {
  if (!j.is_object()) return tl::unexpected(std::string("geometry must be a JSON object like {\"shape\": \"cylinder\", \"radius_m\": 0.035, \"height_m\": 0.2}"));
  if (!j.contains("shape") || !j["shape"].is_string()) return tl::unexpected(std::string("geometry.shape is missing (sphere, cylinder, plate or box)"));
  const auto shape = dsp::shape_from_string(j["shape"].get<std::string>());
  if (!shape) return tl::unexpected("geometry.shape '" + j["shape"].get<std::string>() + "' is not one of sphere, cylinder, plate, box");
  dsp::geometry_hint g;
  g.shape = *shape;
  auto need = [&](const char* key, double& out) -> tl::expected<void, std::string> {
    auto v = number_field(j, "geometry", key);
    if (!v) return tl::unexpected(v.error());
    out = *v;
    return {};
  };
  tl::expected<void, std::string> r;
  switch (g.shape) {
    case dsp::shape_kind::sphere: r = need("radius_m", g.radius_m); break;
    case dsp::shape_kind::cylinder:
      r = need("radius_m", g.radius_m);
      if (r) r = need("height_m", g.height_m);
      break;
    case dsp::shape_kind::plate:
      r = need("width_m", g.width_m);
      if (r) r = need("height_m", g.height_m);
      break;
    case dsp::shape_kind::box:
      r = need("width_m", g.width_m);
      if (r) r = need("height_m", g.height_m);
      if (r) r = need("depth_m", g.depth_m);
      break;
  }
  if (!r) return tl::unexpected(r.error());
  for (const char* key : {"hollow", "solid"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_boolean()) return tl::unexpected("geometry." + std::string(key) + " must be true or false");
    const bool hollow = j[key].get<bool>() == (std::string_view(key) == "hollow");
    if (g.hollow && *g.hollow != hollow) return tl::unexpected(std::string("geometry.hollow and geometry.solid contradict each other"));
    g.hollow = hollow;
  }
  if (j.contains("wall_thickness_m")) {
    auto t = number_field(j, "geometry", "wall_thickness_m");
    if (!t) return tl::unexpected(t.error());
    g.wall_thickness_m = *t;
  }
  auto v = dsp::validate(g);
  if (!v) return tl::unexpected(v.error().message);
  return g;
}

json geometry_to_json(const dsp::geometry_hint& g) {
  json j{{"shape", dsp::to_string(g.shape)}};
  switch (g.shape) {
    case dsp::shape_kind::sphere: j["radius_m"] = g.radius_m; break;
    case dsp::shape_kind::cylinder: j["radius_m"] = g.radius_m; j["height_m"] = g.height_m; break;
    case dsp::shape_kind::plate: j["width_m"] = g.width_m; j["height_m"] = g.height_m; break;
    case dsp::shape_kind::box: j["width_m"] = g.width_m; j["height_m"] = g.height_m; j["depth_m"] = g.depth_m; break;
  }
  if (g.hollow) j["hollow"] = *g.hollow;
  if (g.wall_thickness_m) j["wall_thickness_m"] = *g.wall_thickness_m;
  return j;
}

tl::expected<dsp::geometry_hint, std::string> geometry_from_text_or_file(const std::string& text) {
  std::string body = text;
  std::string origin = "--geometry";
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return tl::unexpected(std::string("--geometry is empty"));
  if (text[first] != '{') {
    auto file = read_text_file(text);
    if (!file) return tl::unexpected("--geometry is neither inline JSON nor a readable file: " + file.error());
    body = *file;
    origin = text;
  }
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded()) return tl::unexpected(origin + ": not valid JSON");
  auto g = geometry_from_json(j);
  if (!g) return tl::unexpected(origin + ": " + g.error());
  return g;
}

json calibration_to_json(const dsp::calibration& c) {
  return json{{"kind", "llmaterial.calibration"},
              {"version", 1},
              {"k_m2", c.k_m2},
              {"k_rel_uncertainty", c.k_rel_uncertainty},
              {"sphere_diameter_m", c.sphere_diameter_m},
              {"sigma_cal_m2", c.sigma_cal_m2},
              {"sigma_cal_effective_m2", c.sigma_cal_effective_m2},
              {"range_m", c.range_m},
              {"angle_deg", c.angle_deg},
              {"snr_db", c.snr_db},
              {"frames", c.frames},
              {"fingerprint", c.fingerprint},
              {"fingerprint_text", c.fingerprint_text},
              {"processing", c.processing},
              {"source", c.source},
              {"created_utc", c.created_utc}};
}

tl::expected<dsp::calibration, std::string> calibration_from_json(const json& j, const std::string& source) {
  if (!j.is_object() || j.value("kind", "") != "llmaterial.calibration") {
    return tl::unexpected(source + ": not an LLMaterial calibration file (expected \"kind\": \"llmaterial.calibration\"; make one with llmaterial calibrate)");
  }
  dsp::calibration c;
  for (auto [key, dst] : {std::pair{"k_m2", &c.k_m2}, std::pair{"k_rel_uncertainty", &c.k_rel_uncertainty},
                          std::pair{"sphere_diameter_m", &c.sphere_diameter_m}, std::pair{"range_m", &c.range_m}}) {
    auto v = number_field(j, "calibration", key);
    if (!v) return tl::unexpected(source + ": " + v.error());
    *dst = *v;
  }
  if (!(c.k_m2 > 0.0) || !std::isfinite(c.k_m2)) return tl::unexpected(source + ": calibration.k_m2 must be positive");
  for (auto [key, dst] : {std::pair{"fingerprint", &c.fingerprint}, std::pair{"processing", &c.processing}}) {
    if (!j.contains(key) || !j[key].is_string()) return tl::unexpected(source + ": calibration." + key + " is missing");
    *dst = j[key].get<std::string>();
  }
  c.sigma_cal_m2 = j.value("sigma_cal_m2", 0.0);
  c.sigma_cal_effective_m2 = j.value("sigma_cal_effective_m2", 0.0);
  c.angle_deg = j.value("angle_deg", 0.0);
  c.snr_db = j.value("snr_db", 0.0);
  c.frames = j.value("frames", 0);
  c.fingerprint_text = j.value("fingerprint_text", "");
  c.source = j.value("source", "");
  c.created_utc = j.value("created_utc", "");
  return c;
}

json parameters_to_json(const dsp::em_result& r) {
  return json{{"range_m", r.range_m},
              {"velocity_mps", r.velocity_mps},
              {"angle_deg", r.angle_deg},
              {"snr_db", r.snr_db},
              {"rcs_m2", opt_number(r.rcs_m2)},
              {"reflection_coefficient", opt_number(r.reflection_coefficient)},
              {"fresnel_coefficient", opt_number(r.fresnel_coefficient)},
              {"relative_permittivity", opt_number(r.relative_permittivity)}};
}

json uncertainty_to_json(const dsp::em_result& r) {
  return json{{"range_m", interval_json(r.range_iv)},
              {"velocity_mps", interval_json(r.velocity_iv)},
              {"angle_deg", interval_json(r.angle_iv)},
              {"snr_db", interval_json(r.snr_db_iv)},
              {"rcs_m2", interval_json(r.rcs_iv)},
              {"reflection_coefficient", interval_json(r.reflection_iv)},
              {"fresnel_coefficient", interval_json(r.fresnel_iv)},
              {"relative_permittivity", interval_json(r.permittivity_iv)},
              {"confidence_level", 0.68}};
}

json flags_to_json(const dsp::em_result& r) {
  const auto& f = r.flags;
  return json{{"normalization", dsp::to_string(f.normalization)},
              {"calibrated", f.calibrated},
              {"conductor_like", f.conductor_like},
              {"low_snr", f.low_snr},
              {"adc_clipping", f.adc_clipping},
              {"fov_edge", f.fov_edge},
              {"near_field", f.near_field},
              {"incidence_outside_model", f.incidence_outside_model},
              {"low_confidence", f.low_confidence},
              {"polarization", dsp::to_string(f.pol)},
              {"incidence_deg", f.incidence_deg}};
}

}  // namespace llmaterial::server
