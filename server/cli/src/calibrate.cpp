// `llmaterial calibrate`: the radar constant K from a metal-sphere capture.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::cli {

void add_calibrate_options(CLI::App* cmd, calibrate_cli& o) {
  add_capture_options(cmd, o.capture);
  cmd->add_option("--sphere-diameter-m", o.sphere_diameter_m, "diameter of the metal sphere (m), e.g. 0.063")->required();
  cmd->add_option("--out", o.out, "where to write the calibration JSON")->required();
  cmd->add_flag("--json", o.json, "print the calibration JSON");
}

int run_calibrate(const calibrate_cli& o) {
  auto measure = to_measure_options(o.capture);
  if (!measure) return fail_with(measure.error());
  auto in = load_inputs(o.capture);
  if (!in) return fail_with(in.error());
  auto cal = pipeline::calibrate(in->cfg, in->capture, in->background ? &*in->background : nullptr, *measure,
                                 o.sphere_diameter_m);
  if (!cal) return fail_with(cal.error());
  if (auto w = pipeline::write_calibration(*cal, o.out); !w) return fail_with(w.error());
  if (o.json) {
    std::cout << pipeline::calibration_to_json(*cal).dump(2) << "\n";
  } else {
    std::printf("calibration written to %s: K = %.4g m^2 (+-%.1f %%), sphere %.1f mm at %.3f m, SNR %.1f dB over %d frames\n",
                o.out.c_str(), cal->k_m2, 100.0 * cal->k_rel_uncertainty, cal->sphere_diameter_m * 1e3, cal->range_m,
                cal->snr_db, cal->frames);
  }
  return 0;
}

}  // namespace llmaterial::cli
