#pragma once
/// The JSON shapes of conventions.md §6 (analysis, calibration, geometry hints). One place, so
/// the CLI and the HTTP API print the same keys.
#include <string>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/dsp/geometry.hpp"

namespace llmaterial::pipeline {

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

struct analysis;
struct stage_timings;
struct map2d;
/// The `analyze --json` object (conventions.md §6): capture, parameters, uncertainty, flags, notes.
nlohmann::json analysis_to_json(const analysis& a);
/// The flags object with background_subtracted.
nlohmann::json flags_to_json(const analysis& a);
/// {"decode", "dsp", "em", "maps"} in milliseconds.
nlohmann::json timings_to_json(const stage_timings& t);
/// A map downsampled (max-pooled) to at most max_rows × max_cols, in dB:
/// {"shape": [rows, cols], "unit": "dB", "rows": {"label", "values"}, "cols": {...}, "values": [[...]]}.
nlohmann::json map_to_json(const map2d& m, int max_rows = 128, int max_cols = 64);

}  // namespace llmaterial::pipeline
