#pragma once
/// What the reasoners and the retrieval query know about a measured object: the eight
/// parameters of conventions.md §3 with their 68 % intervals, the flags and the geometry, as plain
/// values (the server fills it from the DSP result; this library does not include dsp).
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace llmaterial::rag {

/// A value with its 68 % interval; `hi` absent = unbounded above.
struct measured_value {
  double value = 0;
  std::optional<double> lo;
  std::optional<double> hi;
};

/// The geometry hint (conventions.md §4, plus the optional keys of docs/physics.md §4) as the
/// retrieval query and the reasoners read it: parsed once, by geometry_hint_from_json, so that
/// every reader agrees on what a key means.
struct geometry_hint {
  std::string shape;  ///< "sphere" | "cylinder" | "plate" | "box"; empty = no hint
  double radius_m = 0, height_m = 0, width_m = 0, depth_m = 0;  ///< 0 = not given (or not a positive number)
  /// "hollow": true/false, or "solid": false/true ("solid" decides when both are given); a
  /// usable wall thickness implies true unless the hint says otherwise.
  std::optional<bool> hollow;
  /// "wall_thickness_m" when 0 < t < 0.05 m (a thicker "wall" is a body, and the key is ignored).
  std::optional<double> wall_thickness_m;
  nlohmann::json json;  ///< the hint as given (the LLM prompt shows it); null when there is none

  bool given() const { return !shape.empty(); }
};

/// Reads a geometry hint object; anything that is not an object gives an empty hint, keys of the
/// wrong type are ignored.
geometry_hint geometry_hint_from_json(const nlohmann::json& hint);

struct measurement {
  std::optional<measured_value> range_m;
  std::optional<measured_value> velocity_mps;
  std::optional<measured_value> angle_deg;
  std::optional<measured_value> snr_db;
  std::optional<measured_value> rcs_m2;
  std::optional<measured_value> reflection_coefficient;
  std::optional<measured_value> fresnel_coefficient;
  std::optional<measured_value> relative_permittivity;
  // flags (conventions.md §3–4; names as in the analysis JSON)
  std::string normalization = "prca";  ///< geometry | reference | prca
  bool calibrated = false;
  bool conductor_like = false;
  bool low_snr = false;
  bool adc_clipping = false;
  bool fov_edge = false;
  bool near_field = false;
  bool incidence_outside_model = false;
  bool low_confidence = false;
  double incidence_deg = 0;
  geometry_hint geometry;              ///< empty (shape "") when no hint was given
  std::vector<std::string> notes;      ///< the DSP's plain-language remarks
};

/// Reads the `parameters`, `uncertainty` and `flags` objects of an analysis JSON
/// (conventions.md §6 `analyze --json`). Missing keys stay empty; wrong types are ignored.
measurement measurement_from_analysis_json(const nlohmann::json& analysis);

}  // namespace llmaterial::rag
