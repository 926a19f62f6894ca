#pragma once
/// The JSON shapes of conventions.md §6 (analysis, calibration, geometry hints). One place, so
/// the CLI and the HTTP API print the same keys.
#include <string>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/dsp/geometry.hpp"

namespace llmaterial::server {

/// Parses a geometry hint object (conventions.md §4). Errors name the field:
/// "geometry.radius_m must be a number".
tl::expected<dsp::geometry_hint, std::string> geometry_from_json(const nlohmann::json& j);
nlohmann::json geometry_to_json(const dsp::geometry_hint& g);
/// `text` is either inline JSON or the path of a JSON file.
tl::expected<dsp::geometry_hint, std::string> geometry_from_text_or_file(const std::string& text);

nlohmann::json calibration_to_json(const dsp::calibration& c);
/// Errors name the missing or malformed field and the source.
tl::expected<dsp::calibration, std::string> calibration_from_json(const nlohmann::json& j, const std::string& source);

/// `parameters`, `uncertainty` and `flags` objects of the analysis JSON.
nlohmann::json parameters_to_json(const dsp::em_result& r);
nlohmann::json uncertainty_to_json(const dsp::em_result& r);
nlohmann::json flags_to_json(const dsp::em_result& r);

}  // namespace llmaterial::server
