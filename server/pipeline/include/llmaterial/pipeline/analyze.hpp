#pragma once
/// The one place where a capture becomes measured parameters: files → cfg → decode → processing →
/// target → EM estimation → the contract JSON (conventions.md §6). The CLI and (later) the HTTP
/// API call these functions; nothing else strings the stages together.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/dsp/geometry.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/target.hpp"

namespace llmaterial::server {

/// A failure a user can act on: kind (error type for JSON bodies) and one sentence.
struct pipeline_error {
  std::string kind;     ///< "invalid_config", "invalid_capture", "invalid_argument", "mismatch", "no_target", "io", "internal"
  std::string message;
};

template <class T>
using pipeline_result = tl::expected<T, pipeline_error>;

/// How to read the capture bytes; unset fields come from the .cfg (default_layout).
struct layout_request {
  std::optional<dsp::lane_layout> lanes;
  std::optional<dsp::iq_order> iq;
  std::optional<int> num_lanes;
  bool auto_detect = false;  ///< run the formats.md §2.7 self-check and use its winner
};

/// Inputs shared by analyze and calibrate.
struct capture_request {
  std::filesystem::path capture;
  std::filesystem::path cfg;
  std::optional<std::filesystem::path> background;
  layout_request layout;
  std::optional<dsp::target_hint> hint;
  dsp::target_window window;
  dsp::target_options processing;  ///< window/hint fields inside are overridden by the above
};

struct analyze_request : capture_request {
  std::optional<std::filesystem::path> calibration;
  std::optional<std::filesystem::path> reference;  ///< metal object of the same shape (reference mode)
  std::optional<dsp::geometry_hint> geometry;
  std::optional<std::filesystem::path> maps_dir;  ///< write RD/RA maps (PNG, .npy, CSV) here
};

/// A decoded capture with how it was read.
struct loaded_capture {
  dsp::radar_config cfg;
  dsp::decoded_capture decoded;
  std::vector<std::filesystem::path> files;
  std::optional<dsp::layout_detection> detection;
};

/// Everything analyze produced.
struct analysis {
  nlohmann::json json;          ///< {"capture", "parameters", "uncertainty", "flags", "notes"}
  dsp::em_result em;
  dsp::target_measurement target;
};

/// Reads and decodes a capture with `cfg`; applies the layout request.
pipeline_result<loaded_capture> load_capture(const std::filesystem::path& path, const dsp::radar_config& cfg,
                                             const layout_request& layout);
/// Reads and parses a .cfg file.
pipeline_result<dsp::radar_config> load_config(const std::filesystem::path& path);

/// σ_PEC of a hinted shape by the physical-optics model, averaged over the virtual channels of
/// `cfg` exactly as the radar measures (the `geometry` normalisation).
dsp::sigma_pec_model physical_optics_pec_model(const dsp::radar_config& cfg);
/// The same for flat faces placed by their measured azimuth, with the placement uncertainty (physics.md §7).
dsp::sigma_pec_estimator physical_optics_pec_estimator(const dsp::radar_config& cfg);

/// conventions.md `analyze`.
pipeline_result<analysis> analyze(const analyze_request& request);

/// conventions.md `calibrate`: measures the sphere and returns the calibration (not yet written).
pipeline_result<dsp::calibration> calibrate(const capture_request& request, double sphere_diameter_m);

/// Loads a calibration JSON file.
pipeline_result<dsp::calibration> load_calibration(const std::filesystem::path& path);
/// Writes a calibration JSON file atomically.
pipeline_result<void> save_calibration(const dsp::calibration& cal, const std::filesystem::path& path);

/// Human-readable table of an analysis: every parameter with units and its 68 % interval.
std::string format_table(const analysis& a);

/// Parsing helpers shared by the CLI and HTTP options.
std::optional<dsp::lane_layout> lane_layout_from_string(const std::string& s);
std::optional<dsp::iq_order> iq_order_from_string(const std::string& s);

}  // namespace llmaterial::server
