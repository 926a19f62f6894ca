#include "llmaterial/sim/scene_json.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <complex>
#include <initializer_list>
#include <set>
#include <sstream>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/contract_json.hpp"

// Scene JSON (docs/simulator.md has the long form). Every key is optional unless marked *.
//
// {
//   "name": "glass_cup_demo",                 dataset / scene name
//   "description": "free text",
//   "radar": {"cfg": "paper" | "path/radar.cfg"  (relative to the scene file; default "paper")
//             | "cfg_text": "...full .cfg text...",
//             "antenna_spacing_m": 0.002418},
//   "frames": 8, "seed": 1, "noise_std_counts": 2.0, "system_gain": 550,
//   "objects": [{
//     "name": "glass_cup",                    letters, digits, '_', '-', '.' (a directory name)
//    *"material": "soda_lime_glass"           catalogue name (dsp/simulator.hpp), or
//                 | {"eps": [6.31, -0.26], "name": "my_glass", "category": "glass"}   ε = ε′ − jε″
//                 | {"water": true, "temperature_c": 25} | {"metal": true},
//     "category": "glass",                    conventions.md §5; default: the catalogue's
//    *"shape": {"shape": "cylinder", "radius_m": 0.04, "height_m": 0.1},   conventions.md §4
//    *"position_m": [0, 1.04, 0]              centre of the body (middle of a cylinder's axis), or
//    *"range_m": 1.0, "angle_deg": 0, "z_m": 0   front range, azimuth of the centre, centre height
//     "yaw_deg": 0 | "face_radar": true,      plates/boxes: turn the front face (true: toward the radar)
//     "wall": {"thickness_m": 0.0025, "fill": null | "air" | "water" | <material>}
//           | {"layers": [{"material": "pet", "thickness_m": 0.0003}, ...], "fill": ...},
//     "velocity_mps": 0                       radial, positive = receding
//   }],
//   "clutter": [{"name": "wall", "position_m": [0.3, 3.2, 0] | "range_m": 3.2, "angle_deg": 5, "z_m": 0,
//               *"rcs_m2": 0.5}]
// }
//
// Unknown keys are errors (a typo must not silently fall back to a default); every error names
// the field by its path, e.g. "scene.objects[2].shape.radius_m must be > 0 (got -0.02)".

namespace llmaterial::sim {

using pipeline::geometry_from_json;
using pipeline::geometry_to_json;
using pipeline::read_text_file;
using pipeline::write_file_atomic;

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr double pi = 3.14159265358979323846;
using unexpected = tl::unexpected<std::string>;

template <class T>
using expected = tl::expected<T, std::string>;

std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

expected<void> check_keys(const json& j, const std::string& path, std::initializer_list<const char*> allowed) {
  for (const auto& [key, value] : j.items()) {
    if (std::none_of(allowed.begin(), allowed.end(), [&](const char* a) { return key == a; })) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      return unexpected(path + "." + key + " is not a known field (expected one of: " + list + ")");
    }
  }
  return {};
}

expected<std::optional<double>> optional_number(const json& j, const std::string& path, const char* key) {
  if (!j.contains(key) || j.at(key).is_null()) return std::optional<double>{};
  const auto& v = j.at(key);
  if (!v.is_number()) return unexpected(path + "." + key + " must be a number (got " + v.dump() + ")");
  const double d = v.get<double>();
  if (!std::isfinite(d)) return unexpected(path + "." + key + " must be finite");
  return std::optional<double>{d};
}

expected<double> required_number(const json& j, const std::string& path, const char* key) {
  auto v = optional_number(j, path, key);
  if (!v) return unexpected(v.error());
  if (!*v) return unexpected(path + "." + key + " is missing");
  return **v;
}

expected<double> positive_dimension(const json& j, const std::string& path, const char* key) {
  auto v = required_number(j, path, key);
  if (!v) return v;
  if (*v <= 0) return unexpected(path + "." + key + " must be > 0 (got " + num(*v) + ")");
  if (*v > 10) return unexpected(path + "." + key + " must be at most 10 m (got " + num(*v) + "; millimetres given as metres?)");
  return v;
}

expected<dsp::vec3> vec3_field(const json& j, const std::string& path, const char* key) {
  const auto& v = j.at(key);
  if (!v.is_array() || v.size() != 3 || !std::all_of(v.begin(), v.end(), [](const json& e) { return e.is_number(); }))
    return unexpected(path + "." + key + " must be an array of three numbers [x, y, z] in metres (got " + v.dump() + ")");
  dsp::vec3 out{v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
  for (double c : out)
    if (!std::isfinite(c)) return unexpected(path + "." + key + " must be finite");
  return out;
}

bool known_category(const std::string& c) {
  static const std::set<std::string> cats{"metal", "glass",   "ceramic", "plastic", "wood", "paper",
                                          "liquid", "biological", "mineral", "foam", "unknown"};
  return cats.count(c) > 0;
}

bool safe_name(const std::string& n) {
  if (n.empty() || n == "." || n == ".." || n.size() > 100) return false;
  return std::all_of(n.begin(), n.end(), [](unsigned char ch) { return std::isalnum(ch) || ch == '_' || ch == '-' || ch == '.'; });
}

std::string catalogue_names() {
  std::string s;
  for (const auto& m : dsp::material_catalogue()) s += (s.empty() ? "" : ", ") + m.name;
  return s;
}

// A material as the scene names it: physics plus the labels that go into truth.json.
struct named_material {
  dsp::material mat;
  std::string name;
  std::string category;
};

expected<named_material> parse_material(const json& v, const std::string& path) {
  if (v.is_string()) {
    const auto* m = dsp::find_material(v.get<std::string>());
    if (!m) return unexpected(path + " '" + v.get<std::string>() + "' is not a known material (known: " + catalogue_names() +
                              "; or give {\"eps\": [re, im]})");
    return named_material{m->mat, m->name, m->category};
  }
  if (!v.is_object())
    return unexpected(path + " must be a catalogue name or an object like {\"eps\": [6.31, -0.26]} (got " + v.dump() + ")");
  if (auto k = check_keys(v, path, {"eps", "water", "temperature_c", "metal", "name", "category"}); !k) return unexpected(k.error());
  named_material out;
  const int kinds = v.contains("eps") + v.contains("water") + v.contains("metal");
  if (kinds != 1) return unexpected(path + " needs exactly one of eps, water, metal");
  if (v.contains("metal")) {
    if (v["metal"] != true) return unexpected(path + ".metal must be true");
    out = {dsp::material::pec(), "metal", "metal"};
  } else if (v.contains("water")) {
    if (v["water"] != true) return unexpected(path + ".water must be true");
    auto t = optional_number(v, path, "temperature_c");
    if (!t) return unexpected(t.error());
    const double temp = t->value_or(20.0);
    if (temp < 0 || temp > 100) return unexpected(path + ".temperature_c must be in [0, 100] (got " + num(temp) + ")");
    out = {dsp::material::half_space(dsp::medium::water(temp)), "water", "liquid"};
  } else {
    const auto& e = v["eps"];
    if (!e.is_array() || e.size() != 2 || !e[0].is_number() || !e[1].is_number())
      return unexpected(path + ".eps must be [real, imag] with ε = ε′ − jε″, e.g. [6.31, -0.26] (got " + e.dump() + ")");
    const double re = e[0].get<double>(), im = e[1].get<double>();
    if (!std::isfinite(re) || re < 1.0) return unexpected(path + ".eps[0] must be ≥ 1 (got " + num(re) + ")");
    if (!std::isfinite(im) || im > 0)
      return unexpected(path + ".eps[1] must be ≤ 0: ε = ε′ − jε″ with loss ε″ ≥ 0 (got " + num(im) + ")");
    out = {dsp::material::half_space(dsp::medium::constant({re, im})), "custom", "unknown"};
  }
  if (v.contains("name")) {
    if (!v["name"].is_string()) return unexpected(path + ".name must be a string");
    out.name = v["name"].get<std::string>();
  }
  if (v.contains("category")) {
    if (!v["category"].is_string() || !known_category(v["category"].get<std::string>()))
      return unexpected(path + ".category must be one of metal, glass, ceramic, plastic, wood, paper, liquid, biological, "
                               "mineral, foam, unknown (got " + v["category"].dump() + ")");
    out.category = v["category"].get<std::string>();
  }
  return out;
}

// The medium of a material used as a wall layer or container fill. A metal fill (e.g. a lined
// can) is a near-PEC medium so the layered formula still applies.
dsp::medium medium_of(const dsp::material& m) {
  if (m.model == dsp::material_model::pec) return dsp::medium::constant({1.0, -1e9});
  return m.bulk;
}

expected<dsp::geometry_hint> parse_shape(const json& v, const std::string& path) {
  if (!v.is_object()) return unexpected(path + " must be an object like {\"shape\": \"cylinder\", \"radius_m\": 0.035, \"height_m\": 0.2}");
  if (!v.contains("shape") || !v["shape"].is_string()) return unexpected(path + ".shape is missing (sphere, cylinder, plate or box)");
  const auto kind = dsp::shape_from_string(v["shape"].get<std::string>());
  if (!kind) return unexpected(path + ".shape '" + v["shape"].get<std::string>() + "' is not one of sphere, cylinder, plate, box");
  dsp::geometry_hint g;
  g.shape = *kind;
  auto dim = [&](const char* key, double& out) -> expected<void> {
    auto d = positive_dimension(v, path, key);
    if (!d) return unexpected(d.error());
    out = *d;
    return {};
  };
  expected<void> r;
  switch (g.shape) {
    case dsp::shape_kind::sphere:
      r = check_keys(v, path, {"shape", "radius_m"});
      if (r) r = dim("radius_m", g.radius_m);
      break;
    case dsp::shape_kind::cylinder:
      r = check_keys(v, path, {"shape", "radius_m", "height_m"});
      if (r) r = dim("radius_m", g.radius_m);
      if (r) r = dim("height_m", g.height_m);
      break;
    case dsp::shape_kind::plate:
      r = check_keys(v, path, {"shape", "width_m", "height_m"});
      if (r) r = dim("width_m", g.width_m);
      if (r) r = dim("height_m", g.height_m);
      break;
    case dsp::shape_kind::box:
      r = check_keys(v, path, {"shape", "width_m", "height_m", "depth_m"});
      if (r) r = dim("width_m", g.width_m);
      if (r) r = dim("height_m", g.height_m);
      if (r) r = dim("depth_m", g.depth_m);
      break;
  }
  if (!r) return unexpected(r.error());
  return g;
}

// Position given as front range + azimuth (+ centre height) or as the centre itself.
struct placement {
  dsp::vec3 centre{};
  bool by_range = false;
  double range = 0, angle = 0, z = 0;
};

expected<placement> parse_placement(const json& v, const std::string& path) {
  placement p;
  const bool has_pos = v.contains("position_m"), has_range = v.contains("range_m");
  if (has_pos == has_range) return unexpected(path + " needs exactly one of position_m [x, y, z] or range_m (+ angle_deg, z_m)");
  if (has_pos) {
    if (v.contains("angle_deg") || v.contains("z_m"))
      return unexpected(path + ".angle_deg and .z_m go with range_m, not with position_m");
    auto c = vec3_field(v, path, "position_m");
    if (!c) return unexpected(c.error());
    p.centre = *c;
    return p;
  }
  auto r = required_number(v, path, "range_m");
  if (!r) return unexpected(r.error());
  if (*r <= 0.01 || *r > 100) return unexpected(path + ".range_m must be in (0.01, 100] m (got " + num(*r) + ")");
  auto a = optional_number(v, path, "angle_deg");
  if (!a) return unexpected(a.error());
  auto z = optional_number(v, path, "z_m");
  if (!z) return unexpected(z.error());
  p.by_range = true;
  p.range = *r;
  p.angle = a->value_or(0.0);
  p.z = z->value_or(0.0);
  if (std::fabs(p.angle) > 90) return unexpected(path + ".angle_deg must be within ±90° (got " + num(p.angle) + ")");
  return p;
}

expected<dsp::scene_object> parse_object(const json& v, const std::string& path, std::size_t index) {
  if (!v.is_object()) return unexpected(path + " must be an object");
  if (auto k = check_keys(v, path, {"name", "material", "category", "shape", "position_m", "range_m", "angle_deg", "z_m",
                                    "yaw_deg", "face_radar", "wall", "velocity_mps"});
      !k)
    return unexpected(k.error());
  dsp::scene_object o;
  o.name = "object" + std::to_string(index);
  if (v.contains("name")) {
    if (!v["name"].is_string() || !safe_name(v["name"].get<std::string>()))
      return unexpected(path + ".name must be a string of letters, digits, '_', '-' or '.' (it names a directory; got " +
                        v["name"].dump() + ")");
    o.name = v["name"].get<std::string>();
  }
  if (!v.contains("material")) return unexpected(path + ".material is missing (e.g. \"soda_lime_glass\" or {\"eps\": [6.31, -0.26]})");
  auto mat = parse_material(v["material"], path + ".material");
  if (!mat) return unexpected(mat.error());
  o.mat = mat->mat;
  o.material_name = mat->name;
  o.category = mat->category;
  if (v.contains("category")) {
    if (!v["category"].is_string() || !known_category(v["category"].get<std::string>()))
      return unexpected(path + ".category must be one of metal, glass, ceramic, plastic, wood, paper, liquid, biological, "
                               "mineral, foam, unknown (got " + v["category"].dump() + ")");
    o.category = v["category"].get<std::string>();
  }
  if (!v.contains("shape")) return unexpected(path + ".shape is missing");
  auto shape = parse_shape(v["shape"], path + ".shape");
  if (!shape) return unexpected(shape.error());

  if (v.contains("wall")) {
    const auto& w = v["wall"];
    const std::string wp = path + ".wall";
    if (!w.is_object()) return unexpected(wp + " must be an object like {\"thickness_m\": 0.003, \"fill\": null}");
    if (auto k = check_keys(w, wp, {"thickness_m", "layers", "fill"}); !k) return unexpected(k.error());
    if (w.contains("thickness_m") == w.contains("layers")) return unexpected(wp + " needs exactly one of thickness_m or layers");
    dsp::material layered;
    layered.model = dsp::material_model::layered;
    if (w.contains("thickness_m")) {
      if (o.mat.model == dsp::material_model::pec)
        return unexpected(wp + ": a metal wall is opaque, its thickness does not matter; drop the wall");
      auto t = positive_dimension(w, wp, "thickness_m");
      if (!t) return unexpected(t.error());
      if (*t > 0.5) return unexpected(wp + ".thickness_m must be at most 0.5 m (got " + num(*t) + ")");
      layered.layers.push_back({medium_of(o.mat), *t});
    } else {
      const auto& ls = w["layers"];
      if (!ls.is_array() || ls.empty()) return unexpected(wp + ".layers must be a non-empty array");
      for (std::size_t i = 0; i < ls.size(); ++i) {
        const std::string lp = wp + ".layers[" + std::to_string(i) + "]";
        if (!ls[i].is_object()) return unexpected(lp + " must be an object {\"material\": ..., \"thickness_m\": ...}");
        if (auto k = check_keys(ls[i], lp, {"material", "thickness_m"}); !k) return unexpected(k.error());
        if (!ls[i].contains("material")) return unexpected(lp + ".material is missing");
        auto lm = parse_material(ls[i]["material"], lp + ".material");
        if (!lm) return unexpected(lm.error());
        auto t = positive_dimension(ls[i], lp, "thickness_m");
        if (!t) return unexpected(t.error());
        layered.layers.push_back({medium_of(lm->mat), *t});
      }
    }
    if (w.contains("fill") && !w["fill"].is_null() && !(w["fill"].is_string() && w["fill"] == "air")) {
      auto fill = parse_material(w["fill"], wp + ".fill");
      if (!fill) return unexpected(fill.error());
      layered.backing = medium_of(fill->mat);
    }
    o.mat = layered;
  }

  auto place = parse_placement(v, path);
  if (!place) return unexpected(place.error());
  if (v.contains("yaw_deg") && v.contains("face_radar")) return unexpected(path + ": give yaw_deg or face_radar, not both");
  auto yaw = optional_number(v, path, "yaw_deg");
  if (!yaw) return unexpected(yaw.error());
  double yaw_deg = yaw->value_or(0.0);
  if (v.contains("face_radar")) {
    if (!v["face_radar"].is_boolean()) return unexpected(path + ".face_radar must be true or false");
    if (v["face_radar"].get<bool>())
      yaw_deg = place->by_range ? place->angle : std::atan2(place->centre[0], place->centre[1]) * 180 / pi;
  }
  if (place->by_range) {
    o.shape = dsp::place_for_measurement(*shape, place->range, place->angle, place->z, yaw_deg);
    if (std::fabs(dsp::front_range_m(o.shape) - place->range) > 1e-6)
      return unexpected(path + ".range_m " + num(place->range) + " m is closer than the body can be at z_m = " + num(place->z) +
                        " m (its nearest point is " + num(dsp::front_range_m(o.shape)) + " m away)");
  } else {
    o.shape.shape = *shape;
    o.shape.centre_m = place->centre;
    o.shape.yaw_deg = yaw_deg;
  }
  if (dsp::front_range_m(o.shape) < 0.01)
    return unexpected(path + ": the body reaches within 1 cm of the radar at the origin; move it out (position_m is its centre)");

  auto vel = optional_number(v, path, "velocity_mps");
  if (!vel) return unexpected(vel.error());
  o.velocity_mps = vel->value_or(0.0);
  if (std::fabs(o.velocity_mps) > 100) return unexpected(path + ".velocity_mps must be within ±100 m/s (got " + num(o.velocity_mps) + ")");
  return o;
}

expected<dsp::clutter_point> parse_clutter(const json& v, const std::string& path) {
  if (!v.is_object()) return unexpected(path + " must be an object like {\"position_m\": [0, 3, 0], \"rcs_m2\": 0.1}");
  if (auto k = check_keys(v, path, {"name", "position_m", "range_m", "angle_deg", "z_m", "rcs_m2"}); !k) return unexpected(k.error());
  auto place = parse_placement(v, path);
  if (!place) return unexpected(place.error());
  dsp::clutter_point c;
  if (place->by_range) {
    if (std::fabs(place->z) >= place->range) return unexpected(path + ".z_m must be smaller than range_m");
    const double h = std::sqrt(place->range * place->range - place->z * place->z);
    c.position_m = {h * std::sin(place->angle * pi / 180), h * std::cos(place->angle * pi / 180), place->z};
  } else {
    c.position_m = place->centre;
  }
  if (std::hypot(c.position_m[0], c.position_m[1], c.position_m[2]) < 0.01)
    return unexpected(path + ".position_m must be at least 1 cm from the radar");
  auto rcs = required_number(v, path, "rcs_m2");
  if (!rcs) return unexpected(rcs.error());
  if (*rcs < 0) return unexpected(path + ".rcs_m2 must be ≥ 0 (got " + num(*rcs) + ")");
  c.rcs_m2 = *rcs;
  return c;
}

// ------------------------------------------------------------------------------------------
// Writing JSON back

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

json object_to_json(const dsp::scene_object& o) {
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

json optional_json(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }

// Half-power beamwidth of the uniformly weighted azimuth array at boresight (the Δθ of the PRCA,
// conventions.md §3): where |Σ e^{jk·x_v·sin θ}|² falls to half its peak.
double azimuth_hpbw_rad(const dsp::radar_config& cfg) {
  const auto az = cfg.azimuth_channels();
  if (az.size() < 2) return pi;
  const double k = 2 * pi / cfg.derived.wavelength_m;
  auto gain = [&](double th) {
    std::complex<double> s = 0;
    for (int v : az) s += std::polar(1.0, k * cfg.channels[v].x_m * std::sin(th));
    return std::norm(s) / static_cast<double>(az.size() * az.size());
  };
  double lo = 0, hi = 1e-4;
  while (gain(hi) > 0.5 && hi < pi / 2) hi *= 1.2;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (gain(mid) > 0.5 ? lo : hi) = mid;
  }
  return 2 * 0.5 * (lo + hi);
}

// Preset scenes, written in the scene format itself (so they double as examples).
constexpr std::string_view paper_preset = R"json({
  "name": "paper",
  "description": "The paper's seven objects. Containers are empty and thin-walled (glass 2.5-3 mm, porcelain 3.7 and 5.3 mm, PET 0.3 mm): front and back face of the wall share a range bin, so a half-space inversion does not recover the wall's permittivity except by luck (materials.md section 4). Porcelain (eps 6) has a reflection null every 1.0 mm of wall at 61.2 GHz, so +-0.25 mm moves rho between 0.005 and 0.48; the thicknesses sit between null and peak. Radar at the objects' mid-height.",
  "frames": 8, "seed": 1, "noise_std_counts": 2.0,
  "objects": [
    {"name": "metal_bottle", "material": "metal",
     "shape": {"shape": "cylinder", "radius_m": 0.033, "height_m": 0.20}, "range_m": 0.8, "angle_deg": -25},
    {"name": "metal_box", "material": "metal",
     "shape": {"shape": "box", "width_m": 0.12, "height_m": 0.08, "depth_m": 0.06}, "range_m": 1.0, "angle_deg": 0},
    {"name": "glass_bottle", "material": "soda_lime_glass",
     "shape": {"shape": "cylinder", "radius_m": 0.035, "height_m": 0.22}, "range_m": 1.2, "angle_deg": -5,
     "wall": {"thickness_m": 0.003, "fill": null}},
    {"name": "glass_cup", "material": "soda_lime_glass",
     "shape": {"shape": "cylinder", "radius_m": 0.04, "height_m": 0.10}, "range_m": 0.7, "angle_deg": 5,
     "wall": {"thickness_m": 0.0025, "fill": null}},
    {"name": "ceramic_cup", "material": "porcelain",
     "shape": {"shape": "cylinder", "radius_m": 0.04, "height_m": 0.09}, "range_m": 0.9, "angle_deg": -12,
     "wall": {"thickness_m": 0.0037, "fill": null}},
    {"name": "ceramic_mug", "material": "porcelain",
     "shape": {"shape": "cylinder", "radius_m": 0.045, "height_m": 0.10}, "range_m": 1.1, "angle_deg": 28,
     "wall": {"thickness_m": 0.0053, "fill": null}},
    {"name": "plastic_bottle", "material": "pet",
     "shape": {"shape": "cylinder", "radius_m": 0.033, "height_m": 0.21}, "range_m": 1.4, "angle_deg": 10,
     "wall": {"thickness_m": 0.0003, "fill": null}}
  ],
  "clutter": [
    {"name": "back_wall", "position_m": [0.3, 3.2, 0.0], "rcs_m2": 0.5},
    {"name": "table_edge", "position_m": [-0.5, 2.4, -0.25], "rcs_m2": 0.05},
    {"name": "chair", "position_m": [0.9, 2.8, -0.1], "rcs_m2": 0.1}
  ]
})json";

constexpr std::string_view thick_preset = R"json({
  "name": "thick",
  "description": "Solid dielectric bodies (half-spaces: no back-face or internal returns) at 0.4-1.8 m; plates and boxes on boresight facing -y (the orientation the geometry normalisation assumes, conventions.md section 4): the lossless half-space inversion of the Fresnel coefficient should recover eps' to within the material's loss.",
  "frames": 8, "seed": 7, "noise_std_counts": 2.0,
  "objects": [
    {"name": "glass_block", "material": "soda_lime_glass",
     "shape": {"shape": "box", "width_m": 0.15, "height_m": 0.12, "depth_m": 0.08}, "range_m": 0.6, "angle_deg": 0},
    {"name": "borosilicate_rod", "material": "borosilicate_glass",
     "shape": {"shape": "cylinder", "radius_m": 0.03, "height_m": 0.15}, "range_m": 0.9, "angle_deg": -15},
    {"name": "porcelain_block", "material": "porcelain",
     "shape": {"shape": "box", "width_m": 0.10, "height_m": 0.10, "depth_m": 0.05}, "range_m": 1.2, "angle_deg": 0},
    {"name": "alumina_plate", "material": "alumina",
     "shape": {"shape": "plate", "width_m": 0.10, "height_m": 0.10}, "range_m": 1.5, "angle_deg": 0},
    {"name": "hdpe_cylinder", "material": "hdpe",
     "shape": {"shape": "cylinder", "radius_m": 0.05, "height_m": 0.20}, "range_m": 0.4, "angle_deg": 20},
    {"name": "pmma_plate", "material": "pmma",
     "shape": {"shape": "plate", "width_m": 0.20, "height_m": 0.15}, "range_m": 0.8, "angle_deg": 0},
    {"name": "abs_block", "material": "abs",
     "shape": {"shape": "box", "width_m": 0.12, "height_m": 0.08, "depth_m": 0.06}, "range_m": 1.0, "angle_deg": 0},
    {"name": "dry_wood_block", "material": "dry_wood",
     "shape": {"shape": "box", "width_m": 0.15, "height_m": 0.10, "depth_m": 0.08}, "range_m": 1.8, "angle_deg": 0}
  ],
  "clutter": [
    {"name": "back_wall", "position_m": [0.3, 3.2, 0.0], "rcs_m2": 0.5},
    {"name": "table_edge", "position_m": [-0.5, 2.4, -0.25], "rcs_m2": 0.05}
  ]
})json";

constexpr std::string_view calibration_preset = R"json({
  "name": "calibration",
  "description": "The 63 mm metal calibration sphere (sigma = pi r^2 = 3.12e-3 m^2 far field) with its front at 1.0 m on boresight.",
  "frames": 8, "seed": 3, "noise_std_counts": 2.0,
  "objects": [
    {"name": "calibration_sphere", "material": "metal", "shape": {"shape": "sphere", "radius_m": 0.0315}, "range_m": 1.0, "angle_deg": 0}
  ]
})json";

// ------------------------------------------------------------------------------------------
// Dataset writing

struct prepared_radar {
  dsp::radar_config cfg;
  dsp::capture_layout layout;
  std::string cfg_text;
};

expected<prepared_radar> prepare_radar(const scene_spec& s, const write_options& o) {
  prepared_radar p;
  dsp::config_options copt;
  copt.antenna.spacing_m = s.antenna_spacing_m;
  auto first = dsp::parse_radar_config(s.cfg_text, s.cfg_source, copt);
  if (!first) return unexpected(first.error().message);
  const dsp::iq_order iq = o.iq.value_or(first->q_first ? dsp::iq_order::q_first : dsp::iq_order::i_first);
  auto text = cfg_with_iq_order(s.cfg_text, iq);
  if (!text) return unexpected(text.error());
  p.cfg_text = *text;
  auto cfg = dsp::parse_radar_config(p.cfg_text, "radar.cfg", copt);
  if (!cfg) return unexpected(cfg.error().message);
  p.cfg = *cfg;
  p.layout = dsp::default_layout(p.cfg);
  p.layout.lanes = o.lanes;
  p.layout.iq = iq;
  return p;
}

json layout_json(const dsp::capture_layout& l) {
  return {{"lanes", l.lanes == dsp::lane_layout::raw ? "raw" : "delaned"},
          {"iq", l.iq == dsp::iq_order::i_first ? "i-first" : "q-first"},
          {"description", dsp::to_string(l)}};
}

class dataset_writer {
 public:
  dataset_writer(const fs::path& dir, dataset_summary& summary) : dir_(dir), summary_(summary) {}

  expected<void> text(const std::string& rel, const std::string& content) { return bytes(rel, content.data(), content.size()); }
  expected<void> json_file(const std::string& rel, const json& j) { return text(rel, j.dump(2) + "\n"); }
  expected<void> bytes(const std::string& rel, const void* data, std::size_t size) {
    const fs::path path = dir_ / rel;
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    if (ec) return unexpected("cannot create " + path.parent_path().string() + ": " + ec.message());
    auto w = write_file_atomic(path, data, size);
    if (!w) return unexpected(w.error());
    summary_.files.push_back(fs::absolute(path, ec));
    return {};
  }

 private:
  fs::path dir_;
  dataset_summary& summary_;
};

struct written_capture {
  dsp::simulation sim;
  std::size_t bytes = 0;
  std::size_t clipped = 0;
};

expected<written_capture> simulate_and_write(const prepared_radar& radar, const dsp::scene& sc, dataset_writer& out,
                                             const std::string& rel, dataset_summary& summary) {
  auto sim = dsp::simulate(radar.cfg, sc);
  if (!sim) return unexpected(sim.error().message);
  written_capture w;
  const auto data = dsp::encode_capture(sim->cube, radar.cfg, radar.layout, &w.clipped);
  if (data.size() != radar.cfg.derived.bytes_per_frame * static_cast<std::size_t>(sc.frames))
    return unexpected(rel + ": the encoder produced " + std::to_string(data.size()) + " bytes, expected " +
                      std::to_string(radar.cfg.derived.bytes_per_frame * sc.frames));
  if (auto r = out.bytes(rel, data.data(), data.size()); !r) return unexpected(r.error());
  w.bytes = data.size();
  summary.simulate_s += sim->elapsed_s;
  if (w.clipped > 0)
    summary.warnings.push_back(rel + ": " + std::to_string(w.clipped) + " components clipped at the int16 rails; lower system_gain");
  w.sim = std::move(*sim);
  return w;
}

// truth.json of a capture: the first object's truth at the top level (what eval compares), all
// objects under "objects", plus ρ = σ/A_r as the paper's pipeline defines it (conventions.md §3).
json capture_truth(const dsp::simulation& sim, const dsp::scene& sc, const prepared_radar& radar, const std::string& capture_rel) {
  const double hpbw = azimuth_hpbw_rad(radar.cfg);
  const double dr = radar.cfg.derived.range_resolution_m;
  json objects = json::array();
  for (std::size_t i = 0; i < sim.truth.size(); ++i) {
    json t = truth_to_json(sim.truth[i]);
    const double ar = dr * sim.truth[i].range_m * hpbw;
    t["reflection_coefficient"] = ar > 0 ? sim.truth[i].rcs_m2 / ar : 0.0;
    t["prca_m2"] = ar;
    t["object"] = object_to_json(sc.objects[i]);
    objects.push_back(t);
  }
  json j = objects.empty() ? json::object() : objects.front();
  j["kind"] = "llmaterial.truth";
  j["version"] = 1;
  j["capture"] = capture_rel;
  j["layout"] = layout_json(radar.layout);
  j["frames"] = sc.frames;
  j["seed"] = sc.seed;
  j["noise_std_counts"] = sc.noise_std_counts;
  j["system_gain"] = sc.system_gain;
  j["azimuth_hpbw_deg"] = hpbw * 180 / pi;
  j["objects"] = objects;
  return j;
}

dsp::scene calibration_scene(const dsp::scene& base, const write_options& o) {
  dsp::scene cal = base;
  cal.objects.clear();
  dsp::scene_object sphere;
  sphere.name = "calibration_sphere";
  dsp::geometry_hint ball;
  ball.shape = dsp::shape_kind::sphere;
  ball.radius_m = o.calibration_diameter_m / 2;
  sphere.shape = dsp::place_for_measurement(ball, o.calibration_range_m, 0.0);
  sphere.mat = dsp::material::pec();
  cal.objects.push_back(sphere);
  cal.seed = base.seed + 2;
  return cal;
}

// Background, calibration, radar.cfg and scene.json: the files every dataset shares.
expected<json> write_shared(const scene_spec& s, const prepared_radar& radar, const write_options& o, dataset_writer& out,
                            dataset_summary& summary) {
  if (auto r = out.text("radar.cfg", radar.cfg_text); !r) return unexpected(r.error());
  scene_spec as_written = s;
  as_written.cfg_text = radar.cfg_text;
  as_written.cfg_source = "radar.cfg";
  if (auto r = out.json_file("scene.json", scene_to_json(as_written)); !r) return unexpected(r.error());
  json manifest{{"kind", "llmaterial.dataset"},
                {"version", 1},
                {"name", s.name},
                {"generator", "llmaterial physical-optics simulator (docs/simulator.md)"},
                {"radar_cfg", "radar.cfg"},
                {"scene", "scene.json"},
                {"layout", layout_json(radar.layout)},
                {"frames", s.scene.frames},
                {"bytes_per_frame", radar.cfg.derived.bytes_per_frame},
                {"noise_std_counts", s.scene.noise_std_counts},
                {"system_gain", s.scene.system_gain},
                {"seed", s.scene.seed},
                {"background", nullptr},
                {"calibration", nullptr}};
  if (o.background) {
    dsp::scene bg = s.scene;
    bg.objects.clear();
    bg.seed = s.scene.seed + 1;
    auto w = simulate_and_write(radar, bg, out, "background.bin", summary);
    if (!w) return unexpected(w.error());
    manifest["background"] = "background.bin";
  }
  if (o.calibration) {
    if (!(o.calibration_diameter_m > 0) || !(o.calibration_range_m > 0.05))
      return unexpected("calibration sphere: diameter and range must be positive");
    const dsp::scene cal = calibration_scene(s.scene, o);
    auto w = simulate_and_write(radar, cal, out, "calibration/sphere.bin", summary);
    if (!w) return unexpected(w.error());
    json t = capture_truth(w->sim, cal, radar, "sphere.bin");
    t["sphere_diameter_m"] = o.calibration_diameter_m;
    t["sigma_cal_m2"] = pi * std::pow(o.calibration_diameter_m / 2, 2);  // conventions.md §3
    if (auto r = out.json_file("calibration/truth.json", t); !r) return unexpected(r.error());
    manifest["calibration"] = {{"capture", "calibration/sphere.bin"},
                               {"truth", "calibration/truth.json"},
                               {"sphere_diameter_m", o.calibration_diameter_m},
                               {"range_m", w->sim.truth.front().range_m}};
  }
  return manifest;
}

void add_truth_warnings(const dsp::simulation& sim, const prepared_radar& radar, dataset_summary& summary) {
  for (const auto& t : sim.truth) {
    if (t.range_m > radar.cfg.derived.max_range_usable_m)
      summary.warnings.push_back(t.name + ": range " + num(t.range_m) + " m is beyond the usable range " +
                                 num(radar.cfg.derived.max_range_usable_m) + " m");
    // The `geometry` normalisation only knows the hint, range and angle (conventions.md §4): it
    // places the body at the radar's height facing −y. Say so when this object differs from that.
    const double assumed = dsp::effective_rcs_m2(dsp::place_for_measurement(t.geometry, t.range_m, t.angle_deg),
                                                 dsp::material::pec(), radar.cfg.derived.wavelength_m);
    if (t.sigma_pec_m2 > 0 && assumed > 0 && std::fabs(10 * std::log10(assumed / t.sigma_pec_m2)) > 1.0)
      summary.warnings.push_back(t.name + ": σ_PEC of the hinted shape placed at the measured range and angle (" + num(assumed) +
                                 " m²) differs from the true σ_PEC (" + num(t.sigma_pec_m2) +
                                 " m²) by more than 1 dB (turned face or raised body): geometry normalisation will be biased");
  }
}

json entry_json(const capture_entry& e, const prepared_radar& radar) {
  return {{"name", e.name},
          {"capture", e.capture},
          {"geometry", e.geometry.empty() ? json(nullptr) : json(e.geometry)},
          {"truth_file", e.truth_file},
          {"layout", layout_json(radar.layout)},
          {"bytes", e.bytes},
          {"material", e.truth.is_object() && e.truth.contains("material") ? e.truth["material"] : json(nullptr)},
          {"category", e.truth.is_object() && e.truth.contains("category") ? e.truth["category"] : json(nullptr)},
          {"truth", e.truth}};
}

}  // namespace

// ------------------------------------------------------------------------------------------

std::string_view paper_config_text() noexcept { return dsp::paper_radar_cfg_text(); }

tl::expected<scene_spec, std::string> scene_from_json(const json& j, const fs::path& base_dir) {
  const std::string root = "scene";
  if (!j.is_object()) return unexpected(root + " must be a JSON object");
  if (auto k = check_keys(j, root, {"name", "description", "radar", "frames", "seed", "noise_std_counts", "system_gain", "objects", "clutter"}); !k)
    return unexpected(k.error());
  scene_spec s;
  if (j.contains("name")) {
    if (!j["name"].is_string() || !safe_name(j["name"].get<std::string>()))
      return unexpected(root + ".name must be a string of letters, digits, '_', '-' or '.' (got " + j["name"].dump() + ")");
    s.name = j["name"].get<std::string>();
  }
  if (j.contains("description") && !j["description"].is_string()) return unexpected(root + ".description must be a string");

  s.cfg_text = std::string(dsp::paper_radar_cfg_text());
  s.cfg_source = "paper";
  if (j.contains("radar")) {
    const auto& r = j["radar"];
    const std::string rp = root + ".radar";
    if (!r.is_object()) return unexpected(rp + " must be an object like {\"cfg\": \"radar.cfg\"}");
    if (auto k = check_keys(r, rp, {"cfg", "cfg_text", "antenna_spacing_m"}); !k) return unexpected(k.error());
    if (r.contains("cfg") && r.contains("cfg_text")) return unexpected(rp + ": give cfg (a path) or cfg_text, not both");
    if (r.contains("cfg")) {
      if (!r["cfg"].is_string()) return unexpected(rp + ".cfg must be a path string or \"paper\"");
      const std::string c = r["cfg"].get<std::string>();
      if (c != "paper") {
        fs::path path(c);
        if (path.is_relative() && !base_dir.empty()) path = base_dir / path;
        auto text = read_text_file(path);
        if (!text) return unexpected(rp + ".cfg: " + text.error());
        s.cfg_text = *text;
        s.cfg_source = path.string();
      }
    } else if (r.contains("cfg_text")) {
      if (!r["cfg_text"].is_string()) return unexpected(rp + ".cfg_text must be a string");
      s.cfg_text = r["cfg_text"].get<std::string>();
      s.cfg_source = "scene.radar.cfg_text";
    }
    auto d = optional_number(r, rp, "antenna_spacing_m");
    if (!d) return unexpected(d.error());
    if (*d) {
      if (**d <= 0 || **d > 0.05) return unexpected(rp + ".antenna_spacing_m must be in (0, 0.05] m (got " + num(**d) + ")");
      s.antenna_spacing_m = **d;
    }
  }
  dsp::config_options copt;
  copt.antenna.spacing_m = s.antenna_spacing_m;
  if (auto cfg = dsp::parse_radar_config(s.cfg_text, s.cfg_source, copt); !cfg)
    return unexpected(root + ".radar.cfg: " + cfg.error().message);

  if (j.contains("frames")) {
    const auto& f = j["frames"];
    if (!f.is_number_integer() || f.get<long long>() < 1 || f.get<long long>() > 10000)
      return unexpected(root + ".frames must be an integer in [1, 10000] (got " + f.dump() + ")");
    s.scene.frames = f.get<int>();
  }
  if (j.contains("seed")) {
    const auto& f = j["seed"];
    if (!f.is_number_integer() || f.get<long long>() < 0) return unexpected(root + ".seed must be a non-negative integer (got " + f.dump() + ")");
    s.scene.seed = f.get<std::uint64_t>();
  }
  auto noise = optional_number(j, root, "noise_std_counts");
  if (!noise) return unexpected(noise.error());
  if (*noise) {
    if (**noise < 0) return unexpected(root + ".noise_std_counts must be ≥ 0 (got " + num(**noise) + ")");
    s.scene.noise_std_counts = **noise;
  }
  auto gain = optional_number(j, root, "system_gain");
  if (!gain) return unexpected(gain.error());
  if (*gain) {
    if (**gain <= 0) return unexpected(root + ".system_gain must be > 0 (got " + num(**gain) + ")");
    s.scene.system_gain = **gain;
  }
  if (j.contains("objects")) {
    const auto& objs = j["objects"];
    if (!objs.is_array()) return unexpected(root + ".objects must be an array");
    std::set<std::string> names;
    for (std::size_t i = 0; i < objs.size(); ++i) {
      const std::string path = root + ".objects[" + std::to_string(i) + "]";
      auto o = parse_object(objs[i], path, i);
      if (!o) return unexpected(o.error());
      if (!names.insert(o->name).second) return unexpected(path + ".name '" + o->name + "' is used twice");
      s.scene.objects.push_back(std::move(*o));
    }
  }
  if (j.contains("clutter")) {
    const auto& cl = j["clutter"];
    if (!cl.is_array()) return unexpected(root + ".clutter must be an array");
    for (std::size_t i = 0; i < cl.size(); ++i) {
      auto c = parse_clutter(cl[i], root + ".clutter[" + std::to_string(i) + "]");
      if (!c) return unexpected(c.error());
      s.scene.clutter.push_back(*c);
    }
  }
  return s;
}

tl::expected<scene_spec, std::string> scene_from_file(const fs::path& path) {
  auto text = read_text_file(path);
  if (!text) return unexpected(text.error());
  json j;
  try {
    j = json::parse(*text);
  } catch (const json::parse_error& e) {
    return unexpected(path.string() + ": not valid JSON at byte " + std::to_string(e.byte));
  }
  auto s = scene_from_json(j, path.parent_path());
  if (!s) return unexpected(path.string() + ": " + s.error());
  return s;
}

json scene_to_json(const scene_spec& s) {
  json radar{{"antenna_spacing_m", s.antenna_spacing_m}};
  if (s.cfg_text == dsp::paper_radar_cfg_text())
    radar["cfg"] = "paper";
  else
    radar["cfg_text"] = s.cfg_text;
  json objects = json::array();
  for (const auto& o : s.scene.objects) objects.push_back(object_to_json(o));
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
json hint_json(const dsp::scene_object& o) {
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

tl::expected<scene_spec, std::string> preset_scene(std::string_view name) {
  std::string_view text;
  if (name == "paper")
    text = paper_preset;
  else if (name == "thick")
    text = thick_preset;
  else if (name == "calibration")
    text = calibration_preset;
  else
    return unexpected("unknown preset '" + std::string(name) + "' (known: paper, thick, calibration)");
  auto s = scene_from_json(json::parse(text));
  if (!s) return unexpected("preset " + std::string(name) + ": " + s.error());  // a bug in the literal above
  return s;
}

tl::expected<std::string, std::string> cfg_with_iq_order(std::string_view cfg_text, dsp::iq_order iq) {
  std::istringstream in{std::string(cfg_text)};
  std::ostringstream out;
  std::string line;
  bool found = false;
  const bool ends_with_newline = !cfg_text.empty() && cfg_text.back() == '\n';
  bool first = true;
  while (std::getline(in, line)) {
    if (!first) out << '\n';
    first = false;
    std::string body = line;
    const bool cr = !body.empty() && body.back() == '\r';
    if (cr) body.pop_back();
    std::istringstream toks(body);
    std::vector<std::string> t;
    for (std::string tok; toks >> tok;) t.push_back(tok);
    if (!t.empty() && t[0] == "adcbufCfg" && t.size() >= 4) {
      // adcbufCfg <subFrameIdx> <adcOutputFmt> <SampleSwap> <ChanInterleave> <ChirpThreshold> (formats.md §3.2)
      t[3] = iq == dsp::iq_order::q_first ? "1" : "0";
      std::string joined;
      for (const auto& tok : t) joined += (joined.empty() ? "" : " ") + tok;
      out << joined << (cr ? "\r" : "");
      found = true;
    } else {
      out << line;
    }
  }
  if (ends_with_newline) out << '\n';
  if (!found) return unexpected(std::string("radar.cfg has no adcbufCfg line, so the I/Q order of the capture cannot be stated"));
  return out.str();
}

tl::expected<dataset_summary, std::string> write_dataset(const scene_spec& s, const fs::path& out_dir, const write_options& o) {
  dataset_summary summary;
  summary.dir = out_dir;
  auto radar = prepare_radar(s, o);
  if (!radar) return unexpected(radar.error());
  summary.layout = dsp::to_string(radar->layout);
  summary.frames = s.scene.frames;
  summary.bytes_per_frame = radar->cfg.derived.bytes_per_frame;
  dataset_writer out(out_dir, summary);
  auto manifest = write_shared(s, *radar, o, out, summary);
  if (!manifest) return unexpected(manifest.error());

  auto w = simulate_and_write(*radar, s.scene, out, "capture.bin", summary);
  if (!w) return unexpected(w.error());
  add_truth_warnings(w->sim, *radar, summary);
  capture_entry e;
  e.name = s.name;
  e.capture = "capture.bin";
  e.truth_file = "truth.json";
  e.bytes = w->bytes;
  e.clipped = w->clipped;
  json truth = capture_truth(w->sim, s.scene, *radar, "capture.bin");
  if (auto r = out.json_file("truth.json", truth); !r) return unexpected(r.error());
  if (!s.scene.objects.empty()) {
    e.geometry = "geometry.json";
    if (auto r = out.json_file("geometry.json", hint_json(s.scene.objects.front())); !r)
      return unexpected(r.error());
    e.truth = truth;
    e.truth.erase("objects");  // the manifest keeps one copy per capture
  }
  summary.captures.push_back(e);
  (*manifest)["captures"] = json::array({entry_json(e, *radar)});
  if (auto r = out.json_file("dataset.json", *manifest); !r) return unexpected(r.error());
  return summary;
}

tl::expected<dataset_summary, std::string> write_object_dataset(const scene_spec& s, const fs::path& out_dir,
                                                                const write_options& o) {
  std::set<std::string> names;
  for (std::size_t i = 0; i < s.scene.objects.size(); ++i) {
    const auto& n = s.scene.objects[i].name;
    if (!safe_name(n)) return unexpected("scene.objects[" + std::to_string(i) + "].name '" + n + "' cannot name a directory");
    if (!names.insert(n).second) return unexpected("scene.objects[" + std::to_string(i) + "].name '" + n + "' is used twice");
  }
  dataset_summary summary;
  summary.dir = out_dir;
  auto radar = prepare_radar(s, o);
  if (!radar) return unexpected(radar.error());
  summary.layout = dsp::to_string(radar->layout);
  summary.frames = s.scene.frames;
  summary.bytes_per_frame = radar->cfg.derived.bytes_per_frame;
  dataset_writer out(out_dir, summary);
  auto manifest = write_shared(s, *radar, o, out, summary);
  if (!manifest) return unexpected(manifest.error());

  json captures = json::array();
  for (std::size_t i = 0; i < s.scene.objects.size(); ++i) {
    dsp::scene one = s.scene;
    one.objects = {s.scene.objects[i]};
    one.seed = s.scene.seed + 16 + i;
    const std::string dir = "objects/" + s.scene.objects[i].name + "/";
    auto w = simulate_and_write(*radar, one, out, dir + "capture.bin", summary);
    if (!w) return unexpected(w.error());
    add_truth_warnings(w->sim, *radar, summary);
    json truth = capture_truth(w->sim, one, *radar, "capture.bin");
    if (auto r = out.json_file(dir + "truth.json", truth); !r) return unexpected(r.error());
    if (auto r = out.json_file(dir + "geometry.json", hint_json(one.objects.front())); !r)
      return unexpected(r.error());
    capture_entry e;
    e.name = s.scene.objects[i].name;
    e.capture = dir + "capture.bin";
    e.geometry = dir + "geometry.json";
    e.truth_file = dir + "truth.json";
    e.bytes = w->bytes;
    e.clipped = w->clipped;
    e.truth = truth;
    e.truth.erase("objects");
    captures.push_back(entry_json(e, *radar));
    summary.captures.push_back(std::move(e));
  }
  (*manifest)["captures"] = captures;
  if (auto r = out.json_file("dataset.json", *manifest); !r) return unexpected(r.error());
  return summary;
}

}  // namespace llmaterial::sim
