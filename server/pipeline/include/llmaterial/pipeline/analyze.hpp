#pragma once
/// The one place where a capture becomes measured parameters: capture bytes + parsed .cfg →
/// decode → processing → target → EM estimation → an `analysis` struct. Everything here is in
/// memory: reading files, writing maps and printing JSON happen at the edges (CLI, HTTP), which
/// all make these same calls and so get the same numbers. Thread-safe: every call owns its state
/// (FFTW planning is serialised inside dsp), so the daemon runs many on its worker pool.
#include <optional>
#include <string>
#include <vector>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/dsp/geometry.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/target.hpp"
#include "llmaterial/pipeline/error.hpp"
#include "llmaterial/pipeline/image_io.hpp"

namespace llmaterial::pipeline {

/// A capture: the stream's bytes in memory (an upload), or the files that hold it on disk (a
/// `_Raw_0`, `_Raw_1`, … set, read frame by frame when analysed), and where it came from, for
/// messages and the JSON. Owns its bytes.
struct capture_data {
  std::vector<std::byte> bytes;    ///< the stream, unless from_files
  std::string name;                ///< file path or upload name ("capture.bin")
  std::vector<std::string> files;  ///< the files of the stream, in order (empty for uploads)
  bool from_files = false;         ///< the stream is `files` (read_capture); `bytes` stays empty
};

/// How to read the capture bytes; unset fields come from the .cfg (default_layout).
struct layout_request {
  std::optional<dsp::lane_layout> lanes;
  std::optional<dsp::iq_order> iq;
  std::optional<int> num_lanes;
  bool auto_detect = false;  ///< run the formats.md §2.7 self-check and use its winner
};

/// Where and how to look for the target: shared by analyze and calibrate so both process alike.
struct measure_options {
  layout_request layout;
  std::optional<dsp::target_hint> hint;
  dsp::target_window window;
  dsp::target_options processing;  ///< window/hint fields inside are overridden by the above
};

/// Inputs of analyze beyond the capture and its config. Pointers are borrowed for the call.
struct analyze_options {
  measure_options measure;
  const capture_data* background = nullptr;  ///< empty-scene capture, subtracted from every chirp
  const capture_data* reference = nullptr;   ///< metal object of the same shape (reference mode)
  std::optional<dsp::calibration> calibration;
  std::string calibration_name;              ///< where the calibration came from (file, daemon id)
  std::optional<dsp::geometry_hint> geometry;
  bool maps = false;                         ///< also return the RD and RA maps of the last frame
};

/// The RD and RA power maps (linear) of one frame with their axes, and where the target is.
struct analysis_maps {
  map2d rd;  ///< rows range_m, cols velocity_mps
  map2d ra;  ///< rows range_m, cols angle_deg
  int frame = 0;
};

/// Wall-clock time of each stage, in milliseconds.
struct stage_timings {
  double decode_ms = 0;      ///< opening the streams, layout check, background model (frames are decoded fused into dsp)
  double dsp_ms = 0;         ///< decode + processing chain and target measurement, frame by frame
  double em_ms = 0;          ///< σ, ρ, Γ_f, ε_r with σ_PEC
  double maps_ms = 0;
};

/// What the capture decoded as.
struct capture_summary {
  std::string name;
  std::vector<std::string> files;
  dsp::decode_report report;
  std::optional<dsp::layout_detection> detection;
};

/// Everything analyze produced (contract_json.hpp turns it into the `analyze --json` object).
struct analysis {
  dsp::radar_config cfg;
  capture_summary capture;
  std::string background_name;   ///< empty = no background
  std::string reference_name;    ///< empty = no reference
  std::string calibration_name;  ///< empty = uncalibrated
  std::optional<dsp::geometry_hint> geometry;
  std::string processing_id;
  dsp::em_result em;
  dsp::target_measurement target;
  std::optional<analysis_maps> maps;
  stage_timings timings;
};

/// Parses .cfg text; `source` names it in messages ("radar.cfg").
result<dsp::radar_config> parse_config(std::string_view text, const std::string& source);

/// Decodes a whole capture into a cube with `cfg` and the layout request (memory grows with the
/// capture: analyze and calibrate do not use it). Errors: invalid_capture, invalid_config, io.
result<dsp::decoded_capture> decode(const capture_data& capture, const dsp::radar_config& cfg,
                                    const layout_request& layout,
                                    std::optional<dsp::layout_detection>* detection = nullptr);

/// σ_PEC of a hinted shape by the physical-optics model, averaged over the virtual channels of
/// `cfg` exactly as the radar measures (the `geometry` normalisation).
dsp::sigma_pec_model physical_optics_pec_model(const dsp::radar_config& cfg);
/// The same for flat faces placed by their measured azimuth, with the placement uncertainty (physics.md §7).
dsp::sigma_pec_estimator physical_optics_pec_estimator(const dsp::radar_config& cfg);

/// conventions.md `analyze`: a frame_analyzer (frame_analyzer.hpp) run over the capture's frames,
/// read one at a time from memory or from its files. Errors: invalid_capture, invalid_config, mismatch (calibration or
/// background that does not fit the capture's config), no_target, invalid_argument.
result<analysis> analyze(const dsp::radar_config& cfg, const capture_data& capture, const analyze_options& options);

/// conventions.md `calibrate`: measures the metal sphere (diameter in metres), frame by frame as
/// analyze does, and returns the
/// calibration; `created_utc` is now and `source` the capture's name.
result<dsp::calibration> calibrate(const dsp::radar_config& cfg, const capture_data& sphere,
                                   const capture_data* background, const measure_options& options,
                                   double sphere_diameter_m);

/// Checks that `cal` holds for captures taken with `cfg` and this processing (fingerprint).
/// Errors: mismatch, saying which part of the RF chain differs.
result<void> check_calibration(const dsp::calibration& cal, const dsp::radar_config& cfg,
                               const measure_options& options, const std::string& where);

/// Human-readable table of an analysis: every parameter with units and its 68 % interval.
std::string format_table(const analysis& a);

/// Parsing helpers shared by the CLI and HTTP options.
std::optional<dsp::lane_layout> lane_layout_from_string(const std::string& s);
std::optional<dsp::iq_order> iq_order_from_string(const std::string& s);

/// UTC now as "2026-12-17T10:11:12Z".
std::string utc_now();

}  // namespace llmaterial::pipeline
