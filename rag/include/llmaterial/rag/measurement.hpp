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
  std::optional<std::string> shape;    ///< "sphere" | "cylinder" | "plate" | "box" when a hint was given
  nlohmann::json geometry;             ///< the hint as given (null if none)
  std::vector<std::string> notes;      ///< the DSP's plain-language remarks
};

/// Reads the `parameters`, `uncertainty` and `flags` objects of an analysis JSON
/// (conventions.md §6 `analyze --json`). Missing keys stay empty; wrong types are ignored.
measurement measurement_from_analysis_json(const nlohmann::json& analysis);

}  // namespace llmaterial::rag
