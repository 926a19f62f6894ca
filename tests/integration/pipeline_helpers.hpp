#pragma once
/// Test-local glue for the integration tests that start from files on disk (simulated datasets,
/// the real captures): the files are read with pipeline/files.hpp and handed to the in-memory
/// pipeline (analyze, calibrate, identify) exactly as the CLI does. Not part of the library.
#include <filesystem>
#include <optional>
#include <utility>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/identify.hpp"

namespace llmaterial::test {

/// Which files to measure and how: the capture and its .cfg, optionally a background, a
/// calibration file, a reference capture, a geometry hint and a directory for the maps.
struct file_request {
  std::filesystem::path capture;
  std::filesystem::path cfg;
  std::optional<std::filesystem::path> background;
  std::optional<std::filesystem::path> calibration;
  std::optional<std::filesystem::path> reference;
  pipeline::measure_options measure;
  std::optional<dsp::geometry_hint> geometry;
  std::optional<std::filesystem::path> maps_dir;  ///< also write rd_map/ra_map (PNG, .npy, CSV) here
};

/// read_capture of an optional path (nullopt stays nullopt).
inline pipeline::result<std::optional<pipeline::capture_data>> read_optional_capture(
    const std::optional<std::filesystem::path>& path) {
  if (!path) return std::optional<pipeline::capture_data>{};
  auto c = pipeline::read_capture(*path);
  if (!c) return tl::unexpected(c.error());
  return std::optional<pipeline::capture_data>(std::move(*c));
}

/// calibrate on files: r.capture is the metal sphere (diameter in metres).
inline pipeline::result<dsp::calibration> calibrate_files(const file_request& r, double sphere_diameter_m) {
  auto cfg = pipeline::read_config(r.cfg);
  if (!cfg) return tl::unexpected(cfg.error());
  auto sphere = pipeline::read_capture(r.capture);
  if (!sphere) return tl::unexpected(sphere.error());
  auto bg = read_optional_capture(r.background);
  if (!bg) return tl::unexpected(bg.error());
  return pipeline::calibrate(*cfg, *sphere, *bg ? &**bg : nullptr, r.measure, sphere_diameter_m);
}

/// analyze on files (and write the maps when r.maps_dir is set).
inline pipeline::result<pipeline::analysis> analyze_files(const file_request& r) {
  auto cfg = pipeline::read_config(r.cfg);
  if (!cfg) return tl::unexpected(cfg.error());
  pipeline::analyze_options o;
  o.measure = r.measure;
  o.geometry = r.geometry;
  o.maps = r.maps_dir.has_value();
  if (r.calibration) {
    auto cal = pipeline::read_calibration(*r.calibration);
    if (!cal) return tl::unexpected(cal.error());
    o.calibration = std::move(*cal);
    o.calibration_name = r.calibration->string();
  }
  auto capture = pipeline::read_capture(r.capture);
  if (!capture) return tl::unexpected(capture.error());
  auto bg = read_optional_capture(r.background);
  if (!bg) return tl::unexpected(bg.error());
  auto ref = read_optional_capture(r.reference);
  if (!ref) return tl::unexpected(ref.error());
  o.background = *bg ? &**bg : nullptr;
  o.reference = *ref ? &**ref : nullptr;
  auto a = pipeline::analyze(*cfg, *capture, o);
  if (!a) return tl::unexpected(a.error());
  if (r.maps_dir) {
    auto w = pipeline::write_maps(*r.maps_dir, *a->maps);
    if (!w) return tl::unexpected(w.error());
  }
  return a;
}

/// analyze + identify: the analysis, what identify produced, and the `identify --json` object
/// (the analysis JSON plus "identification").
struct identified {
  pipeline::analysis analysis;
  pipeline::identification_result result;
  nlohmann::json json;
};

inline pipeline::result<identified> identify_files(const file_request& r, pipeline::knowledge_base* kb,
                                                   const pipeline::identify_options& options,
                                                   const pipeline::reasoner& reason) {
  auto a = analyze_files(r);
  if (!a) return tl::unexpected(a.error());
  auto id = pipeline::identify(*a, kb, options, reason);
  if (!id) return tl::unexpected(id.error());
  identified out{std::move(*a), std::move(*id), {}};
  out.json = pipeline::analysis_to_json(out.analysis);
  out.json["identification"] = pipeline::identification_to_json(out.result);
  return out;
}

}  // namespace llmaterial::test
