#include "llmaterial/sim/demo_dataset.hpp"

#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::sim {

using pipeline::error_kind;

pipeline::result<demo_dataset> prepare_demo(const std::filesystem::path& dir, const std::string& preset,
                                            const write_options& options) {
  auto spec = preset_scene(preset);
  if (!spec) return pipeline::fail(error_kind::invalid_argument, spec.error());
  auto ds = write_object_dataset(*spec, dir, options);
  if (!ds) return pipeline::fail(error_kind::io, ds.error());
  demo_dataset d;
  d.summary = std::move(*ds);
  d.cfg_path = dir / "radar.cfg";
  d.background_path = dir / "background.bin";
  d.calibration_path = dir / "calibration.json";
  auto cfg = pipeline::read_config(d.cfg_path);
  if (!cfg) return tl::unexpected(cfg.error());
  d.cfg = std::move(*cfg);
  auto sphere = pipeline::read_capture(dir / "calibration" / "sphere.bin");
  if (!sphere) return tl::unexpected(sphere.error());
  auto bg = pipeline::read_capture(d.background_path);
  if (!bg) return tl::unexpected(bg.error());
  auto cal = pipeline::calibrate(d.cfg, *sphere, &*bg, {}, options.calibration_diameter_m);
  if (!cal) return tl::unexpected(pipeline::error{cal.error().kind, "calibration: " + cal.error().message, cal.error().where});
  d.calibration = std::move(*cal);
  if (auto w = pipeline::write_calibration(d.calibration, d.calibration_path); !w) return tl::unexpected(w.error());
  return d;
}

}  // namespace llmaterial::sim
