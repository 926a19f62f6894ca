#pragma once
/// The ready-made demo: a simulated preset dataset on disk, calibrated with its own metal sphere
/// and with its empty-scene background — what `llmaterial demo` measures and what
/// `llmaterial serve --demo` starts with.
#include <filesystem>
#include <string>

#include "llmaterial/dsp/em_estimation.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/sim/scene_json.hpp"

namespace llmaterial::sim {

struct demo_dataset {
  dataset_summary summary;                 ///< the object captures (paths relative to summary.dir)
  std::filesystem::path cfg_path;          ///< DIR/radar.cfg
  std::filesystem::path background_path;   ///< DIR/background.bin
  std::filesystem::path calibration_path;  ///< DIR/calibration.json (written)
  dsp::radar_config cfg;
  dsp::calibration calibration;
};

/// Simulates `preset` into `dir` (one capture per object), calibrates with the dataset's sphere
/// and background, and writes DIR/calibration.json. Errors: the preset, the writer, calibration.
pipeline::result<demo_dataset> prepare_demo(const std::filesystem::path& dir, const std::string& preset,
                                            const write_options& options = {});

}  // namespace llmaterial::sim
