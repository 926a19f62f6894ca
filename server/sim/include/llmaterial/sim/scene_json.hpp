#pragma once
/// Scene JSON ↔ simulator structs, truth JSON, the built-in presets, and writing simulated
/// datasets (captures + radar.cfg + truth) to a directory. The format is documented in
/// docs/simulator.md and in the comment block at the top of scene_json.cpp.
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>
#include <tl/expected.hpp>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/radar_config.hpp"
#include "llmaterial/dsp/simulator.hpp"

namespace llmaterial::sim {

/// A scene as read from scene JSON: the radar configuration text plus the simulator scene.
struct scene_spec {
  std::string name = "scene";
  std::string cfg_text;                       ///< .cfg text (the paper config when the JSON omits it)
  std::string cfg_source = "paper";           ///< "paper", or the path it was read from
  double antenna_spacing_m = 2.418e-3;        ///< element spacing d (conventions.md §1)
  dsp::scene scene;
};

/// The paper radar configuration (formats.md §3.5), same bytes as config/iwr6843isk_paper.cfg.
std::string_view paper_config_text() noexcept;

/// Parses scene JSON. Relative `radar.cfg` paths resolve against `base_dir`. The radar config is
/// parsed too, so a bad .cfg is reported here. Errors name the field:
/// "scene.objects[2].shape.radius_m must be > 0 (got -0.02)".
tl::expected<scene_spec, std::string> scene_from_json(const nlohmann::json& j,
                                                      const std::filesystem::path& base_dir = {});
/// Reads and parses a scene file ("FILE: not valid JSON at byte N" and the errors above).
tl::expected<scene_spec, std::string> scene_from_file(const std::filesystem::path& path);
/// The scene as JSON that scene_from_json reads back to the same scene: positions as resolved
/// centres, the radar config embedded as `cfg_text`.
nlohmann::json scene_to_json(const scene_spec& s);

/// Truth of one object (keys of conventions.md §3 where they apply, see docs/simulator.md).
nlohmann::json truth_to_json(const dsp::object_truth& t);

/// Built-in scenes: "paper" (the paper's seven objects, thin-walled containers), "thick" (solid
/// dielectrics at 0.4–1.8 m, where the half-space inversion should recover ε), "calibration"
/// (the 63 mm metal sphere at 1.0 m). Errors list the known names.
tl::expected<scene_spec, std::string> preset_scene(std::string_view name);
/// Names accepted by preset_scene, in a stable order.
std::vector<std::string> preset_names();

/// The .cfg text with every adcbufCfg SampleSwap set for `iq` (1 = Q first, formats.md §2.4), so
/// the config always agrees with the bytes written. Errors: no adcbufCfg line.
tl::expected<std::string, std::string> cfg_with_iq_order(std::string_view cfg_text, dsp::iq_order iq);

/// How datasets are written.
struct write_options {
  dsp::lane_layout lanes = dsp::lane_layout::raw;
  std::optional<dsp::iq_order> iq;        ///< default: the config's SampleSwap (paper cfg: Q first)
  bool background = true;                 ///< background.bin: the scene without objects
  bool calibration = true;                ///< calibration/sphere.bin: 63 mm metal sphere
  double calibration_range_m = 1.0;       ///< front range of the calibration sphere, boresight
  double calibration_diameter_m = 0.063;
};

/// One capture of a dataset (paths relative to the dataset directory).
struct capture_entry {
  std::string name;
  std::string capture;        ///< e.g. "objects/glass_cup/capture.bin"
  std::string geometry;       ///< "" when the capture has no object
  std::string truth_file;
  nlohmann::json truth;       ///< the truth of the capture's (first) object, or null
  std::size_t bytes = 0;
  std::size_t clipped = 0;    ///< int16 components saturated by the encoder
};

/// What write_dataset / write_object_dataset produced.
struct dataset_summary {
  std::filesystem::path dir;
  std::string layout;                       ///< e.g. "raw/q-first/2-lane/blocks"
  int frames = 0;
  std::size_t bytes_per_frame = 0;
  std::vector<capture_entry> captures;      ///< object captures (not background/calibration)
  std::vector<std::filesystem::path> files; ///< every file written, absolute
  double simulate_s = 0;                    ///< time spent simulating
  std::vector<std::string> warnings;        ///< clipping, objects beyond the usable range, ...
};

/// Writes one capture of the whole scene: OUT/{radar.cfg, capture.bin, truth.json, geometry.json
/// (first object), background.bin, calibration/sphere.bin, calibration/truth.json, scene.json,
/// dataset.json}. Seeds: capture = seed, background = seed+1, calibration = seed+2.
/// Errors: invalid scene or config, unwritable directory (the message says which file).
tl::expected<dataset_summary, std::string> write_dataset(const scene_spec& s, const std::filesystem::path& out_dir,
                                                         const write_options& options = {});

/// Writes one capture per object (each with the scene's clutter) under
/// OUT/objects/<name>/{capture.bin, geometry.json, truth.json}, sharing OUT/radar.cfg,
/// background.bin, calibration/ and a manifest OUT/dataset.json. Object i uses seed+16+i.
/// Errors as write_dataset, plus duplicate or unsafe object names.
tl::expected<dataset_summary, std::string> write_object_dataset(const scene_spec& s,
                                                                const std::filesystem::path& out_dir,
                                                                const write_options& options = {});

}  // namespace llmaterial::sim
