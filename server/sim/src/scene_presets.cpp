// The built-in scenes (scene_json.hpp preset_scene): written in the scene format itself, so they
// double as examples, and read through scene_from_json like any scene file.
#include "llmaterial/sim/scene_json.hpp"

#include <string>
#include <string_view>

#include "scene_json_internal.hpp"

namespace llmaterial::sim {

using nlohmann::json;
using detail::unexpected;

namespace {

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

}  // namespace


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
}  // namespace llmaterial::sim
