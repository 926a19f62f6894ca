// Scene, object and truth JSON written back (scene_json.hpp): scene_to_json reads back through
// scene_from_json to the same scene; materials are named by catalogue entry where one matches.
#include "llmaterial/sim/scene_json.hpp"

#include <cmath>
#include <optional>
#include <string>

#include "llmaterial/pipeline/contract_json.hpp"
#include "scene_json_internal.hpp"

namespace llmaterial::sim {

using pipeline::geometry_to_json;

using nlohmann::json;

namespace {

bool same_medium(const dsp::medium& a, const dsp::medium& b) {
  if (a.debye_water != b.debye_water) return false;
  return a.debye_water ? a.temperature_c == b.temperature_c : a.eps == b.eps;
}

json medium_to_json(const dsp::medium& m, const std::string& preferred) {
  if (const auto* c = dsp::find_material(preferred); c && c->mat.model == dsp::material_model::half_space && same_medium(c->mat.bulk, m))
    return c->name;
  for (const auto& c : dsp::material_catalogue())
    if (c.mat.model == dsp::material_model::half_space && same_medium(c.mat.bulk, m)) return c.name;
  if (m.debye_water) return json{{"water", true}, {"temperature_c", m.temperature_c}};
  if (m.eps.imag() < -1e8) return "metal";
  return json{{"eps", json::array({m.eps.real(), m.eps.imag()})}};
}

json material_to_json(const dsp::scene_object& o) {
  switch (o.mat.model) {
    case dsp::material_model::pec:
      return o.material_name == "metal" ? json("metal") : json{{"metal", true}, {"name", o.material_name}};
    case dsp::material_model::half_space: {
      json m = medium_to_json(o.mat.bulk, o.material_name);
      if (m.is_object() && o.material_name != "custom") m["name"] = o.material_name;
      return m;
    }
    case dsp::material_model::layered: {
      // The material names the wall; the physics is in "wall.layers".
      if (const auto* c = dsp::find_material(o.material_name)) return c->name;
      json m = o.mat.layers.empty() ? json{{"eps", json::array({1.0, 0.0})}} : medium_to_json(o.mat.layers.front().m, "");
      if (m.is_string()) return m;
      m["name"] = o.material_name;
      return m;
    }
  }
  return "metal";
}

json optional_json(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }

}  // namespace

json detail::object_to_json(const dsp::scene_object& o) {
  json j{{"name", o.name},
         {"material", material_to_json(o)},
         {"category", o.category},
         {"shape", geometry_to_json(o.shape.shape)},
         {"position_m", json::array({o.shape.centre_m[0], o.shape.centre_m[1], o.shape.centre_m[2]})}};
  if (o.shape.yaw_deg != 0) j["yaw_deg"] = o.shape.yaw_deg;
  if (o.velocity_mps != 0) j["velocity_mps"] = o.velocity_mps;
  if (o.mat.model == dsp::material_model::layered) {
    json layers = json::array();
    for (const auto& l : o.mat.layers) layers.push_back({{"material", medium_to_json(l.m, o.material_name)}, {"thickness_m", l.thickness_m}});
    const bool air = !o.mat.backing.debye_water && o.mat.backing.eps == dsp::cdouble(1.0, 0.0);
    j["wall"] = {{"layers", layers}, {"fill", air ? json(nullptr) : medium_to_json(o.mat.backing, "")}};
  }
  return j;
}

json scene_to_json(const scene_spec& s) {
  json radar{{"antenna_spacing_m", s.antenna_spacing_m}};
  if (s.cfg_text == dsp::paper_radar_cfg_text())
    radar["cfg"] = "paper";
  else
    radar["cfg_text"] = s.cfg_text;
  json objects = json::array();
  for (const auto& o : s.scene.objects) objects.push_back(detail::object_to_json(o));
  json clutter = json::array();
  for (const auto& c : s.scene.clutter)
    clutter.push_back({{"position_m", json::array({c.position_m[0], c.position_m[1], c.position_m[2]})}, {"rcs_m2", c.rcs_m2}});
  return {{"name", s.name},
          {"radar", radar},
          {"frames", s.scene.frames},
          {"seed", s.scene.seed},
          {"noise_std_counts", s.scene.noise_std_counts},
          {"system_gain", s.scene.system_gain},
          {"objects", objects},
          {"clutter", clutter}};
}

// The geometry hint a dataset ships for an object: its shape, and whether it is hollow (a
// thin-walled container) or solid — what the person placing the object, or a camera, knows; never
// the wall's thickness or material. Conductors get neither (a metal body reflects from its surface
// either way).
json detail::hint_json(const dsp::scene_object& o) {
  json g = geometry_to_json(o.shape.shape);
  if (o.mat.model == dsp::material_model::layered) g["hollow"] = true;
  if (o.mat.model == dsp::material_model::half_space) g["hollow"] = false;
  return g;
}

json truth_to_json(const dsp::object_truth& t) {
  return {{"name", t.name},
          {"material", t.material},
          {"category", t.category},
          {"geometry", geometry_to_json(t.geometry)},
          {"centre_m", json::array({t.centre_m[0], t.centre_m[1], t.centre_m[2]})},
          {"range_m", t.range_m},
          {"angle_deg", t.angle_deg},
          {"elevation_deg", t.elevation_deg},
          {"incidence_deg", t.incidence_deg},
          {"velocity_mps", t.velocity_mps},
          {"rcs_m2", t.rcs_m2},
          {"rcs_band_mean_m2", t.rcs_band_mean_m2},
          {"sigma_pec_m2", t.sigma_pec_m2},
          {"fresnel_coefficient", t.fresnel_coefficient},
          {"material_gamma0", t.material_gamma0},
          {"relative_permittivity", optional_json(t.relative_permittivity)},
          {"apparent_permittivity", optional_json(t.apparent_permittivity)},
          {"conductor_like", !t.relative_permittivity.has_value()},
          {"expected_amplitude_counts", t.expected_amplitude_counts}};
}

std::vector<std::string> preset_names() { return {"paper", "thick", "calibration"}; }
}  // namespace llmaterial::sim
