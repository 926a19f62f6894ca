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
#include "scene_json_internal.hpp"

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
using pipeline::read_text_file;

using nlohmann::json;
namespace fs = std::filesystem;

using detail::expected;
using detail::num;
using detail::pi;
using detail::safe_name;
using detail::unexpected;

std::string detail::num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

bool detail::safe_name(const std::string& n) {
  if (n.empty() || n == "." || n == ".." || n.size() > 100) return false;
  return std::all_of(n.begin(), n.end(), [](unsigned char ch) { return std::isalnum(ch) || ch == '_' || ch == '-' || ch == '.'; });
}

namespace {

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

}  // namespace llmaterial::sim
