// The `llmaterial` command line (conventions.md §6). Thin: parse options, call the pipeline,
// print. Every failure ends as one line on stderr and a non-zero exit code, never a stack trace.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>
#include <optional>
#include <string>

#include "llmaterial/server/cli_commands.hpp"
#include "llmaterial/server/json_shapes.hpp"
#include "llmaterial/server/pipeline.hpp"

namespace fs = std::filesystem;
using namespace llmaterial::server;

namespace {

// Exit codes: 0 ok, 1 internal error, 2 bad input (usage, files, cfg, capture), 3 nothing to measure.
int report(const pipeline_error& e) { return fail_with(e); }

struct capture_cli {
  std::string capture, cfg, background, layout = "", iq = "";
  int lanes = 0;
  double hint_range_m = 0, hint_angle_deg = 1e9;
  double min_range_m = 0.2, max_range_m = 5.0, max_angle_deg = 60.0;
  std::string doa = "capon";
};

void add_capture_options(CLI::App* cmd, capture_cli& o, bool with_capture_arg = true) {
  if (with_capture_arg) cmd->add_option("CAPTURE", o.capture, "DCA1000 capture (.bin; X_Raw_0.bin pulls in X_Raw_1.bin, ...)")->required();
  cmd->add_option("--cfg", o.cfg, "TI mmWave SDK radar .cfg the capture was recorded with")->required();
  cmd->add_option("--background", o.background, "empty-scene capture, subtracted from every chirp (complex)");
  cmd->add_option("--layout", o.layout, "byte layout: raw (DCA1000 lanes, Studio), delaned (DCA1000EVM_CLI reorder) or auto (self-check)")
      ->check(CLI::IsMember({"raw", "delaned", "auto"}));
  cmd->add_option("--iq", o.iq, "I/Q order (default from adcbufCfg SampleSwap)")->check(CLI::IsMember({"i-first", "q-first"}));
  cmd->add_option("--lanes", o.lanes, "LVDS lanes: 2 (xWR16xx/18xx/68xx) or 4 (xWR12xx/14xx)")->check(CLI::IsMember({2, 4}));
  cmd->add_option("--target-range-m", o.hint_range_m, "look for the target near this range (m)");
  cmd->add_option("--target-angle-deg", o.hint_angle_deg, "... and this azimuth (deg, positive toward +x)");
  cmd->add_option("--min-range-m", o.min_range_m, "search window: nearest range (m)")->capture_default_str();
  cmd->add_option("--max-range-m", o.max_range_m, "search window: farthest range (m)")->capture_default_str();
  cmd->add_option("--max-angle-deg", o.max_angle_deg, "search window: |azimuth| limit (deg)")->capture_default_str();
  cmd->add_option("--doa", o.doa, "angle estimator: capon or bartlett")->check(CLI::IsMember({"capon", "bartlett"}))->capture_default_str();
}

template <class Req>
std::optional<pipeline_error> fill_capture_request(const capture_cli& o, Req& r) {
  r.capture = o.capture;
  r.cfg = o.cfg;
  if (!o.background.empty()) r.background = fs::path(o.background);
  if (o.layout == "auto") r.layout.auto_detect = true;
  else if (!o.layout.empty()) r.layout.lanes = lane_layout_from_string(o.layout);
  if (!o.iq.empty()) r.layout.iq = iq_order_from_string(o.iq);
  if (o.lanes) r.layout.num_lanes = o.lanes;
  if (o.hint_range_m != 0) {
    if (!(o.hint_range_m > 0)) return pipeline_error{"invalid_argument", "--target-range-m must be positive"};
    llmaterial::dsp::target_hint h;
    h.range_m = o.hint_range_m;
    if (o.hint_angle_deg != 1e9) h.angle_deg = o.hint_angle_deg;
    r.hint = h;
  }
  if (!(o.min_range_m >= 0) || !(o.max_range_m > o.min_range_m)) {
    return pipeline_error{"invalid_argument", "the search window needs 0 <= --min-range-m < --max-range-m"};
  }
  r.window.min_range_m = o.min_range_m;
  r.window.max_range_m = o.max_range_m;
  r.window.min_angle_deg = -o.max_angle_deg;
  r.window.max_angle_deg = o.max_angle_deg;
  r.processing.measure.angle_method =
      o.doa == "bartlett" ? llmaterial::dsp::doa_method::bartlett : llmaterial::dsp::doa_method::capon;
  return std::nullopt;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"LLMaterial: what is this object made of? Radar (TI IWR6843ISK + DCA1000) material identification."};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("llmaterial ") + LLMATERIAL_VERSION);

  // --- analyze
  capture_cli an;
  std::string an_cal, an_geometry, an_reference, an_maps;
  bool an_json = false;
  auto* analyze_cmd = app.add_subcommand("analyze", "measure the eight parameters of the object in a capture");
  add_capture_options(analyze_cmd, an);
  analyze_cmd->add_option("--calibration", an_cal, "calibration JSON from `llmaterial calibrate` (needed for sigma, rho, Gamma_f, eps_r)");
  analyze_cmd->add_option("--geometry", an_geometry, "shape hint: inline JSON or a file, e.g. {\"shape\":\"cylinder\",\"radius_m\":0.035,\"height_m\":0.2}");
  analyze_cmd->add_option("--reference", an_reference, "capture of a metal object of the same shape at about the same range");
  analyze_cmd->add_option("--maps", an_maps, "write range-Doppler and range-azimuth maps (PNG, .npy, CSV) to this directory");
  analyze_cmd->add_flag("--json", an_json, "print the contract JSON instead of a table");

  // --- calibrate
  capture_cli ca;
  double ca_diameter = 0;
  std::string ca_out;
  bool ca_json = false;
  auto* calibrate_cmd = app.add_subcommand("calibrate", "derive the radar constant K from a metal-sphere capture");
  add_capture_options(calibrate_cmd, ca);
  calibrate_cmd->add_option("--sphere-diameter-m", ca_diameter, "diameter of the metal sphere (m), e.g. 0.063")->required();
  calibrate_cmd->add_option("--out", ca_out, "where to write the calibration JSON")->required();
  calibrate_cmd->add_flag("--json", ca_json, "print the calibration JSON");

  // --- identify: analyze + knowledge base + reasoner
  capture_cli id;
  std::string id_cal, id_geometry, id_reference;
  bool id_json = false, id_no_rag = false;
  llm_cli id_llm;
  kb_cli id_kb;
  auto* identify_cmd = app.add_subcommand("identify", "measure the object and name its material (retrieval + reasoning, with citations)");
  add_capture_options(identify_cmd, id);
  identify_cmd->add_option("--calibration", id_cal, "calibration JSON from `llmaterial calibrate`");
  identify_cmd->add_option("--geometry", id_geometry, "shape hint: inline JSON or a file");
  identify_cmd->add_option("--reference", id_reference, "capture of a metal object of the same shape at about the same range");
  identify_cmd->add_flag("--no-rag", id_no_rag, "reason without the knowledge base (the paper's ablation)");
  identify_cmd->add_flag("--json", id_json, "print the contract JSON");
  add_llm_options(identify_cmd, id_llm);
  add_kb_options(identify_cmd, id_kb);

  // --- kb, eval
  kb_command_cli kbo;
  auto* kb_cmd = app.add_subcommand("kb", "manage the knowledge base (add, list, remove, search, reindex)");
  const auto kb_cmds = add_kb_commands(kb_cmd, kbo);
  eval_cli ev;
  auto* eval_cmd = app.add_subcommand("eval", "identify every object of a simulated dataset with and without RAG (ablation table)");
  add_eval_options(eval_cmd, ev);

  // --- simulate, demo (cli_commands.cpp)
  simulate_cli sim;
  auto* simulate_cmd = app.add_subcommand("simulate", "write simulated DCA1000 captures (scene JSON or --preset) with truth.json");
  add_simulate_options(simulate_cmd, sim);
  demo_cli demo;
  auto* demo_cmd = app.add_subcommand("demo", "simulate the paper's seven objects, calibrate and measure them all");
  add_demo_options(demo_cmd, demo);

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --help-all, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // Bad command line: one line in the same shape as every other error, exit code 2.
    return fail_line(std::string(e.what()) + " (see llmaterial --help)");
  }

  try {
    if (*analyze_cmd) {
      analyze_request req;
      if (auto e = fill_capture_request(an, req)) return report(*e);
      if (!an_cal.empty()) req.calibration = fs::path(an_cal);
      if (!an_reference.empty()) req.reference = fs::path(an_reference);
      if (!an_maps.empty()) req.maps_dir = fs::path(an_maps);
      if (!an_geometry.empty()) {
        auto g = geometry_from_text_or_file(an_geometry);
        if (!g) return report({"invalid_argument", g.error()});
        req.geometry = *g;
      }
      auto a = analyze(req);
      if (!a) return report(a.error());
      if (an_json) std::cout << a->json.dump(2) << "\n";
      else std::cout << format_table(*a);
      return 0;
    }
    if (*calibrate_cmd) {
      capture_request req;
      if (auto e = fill_capture_request(ca, req)) return report(*e);
      auto cal = calibrate(req, ca_diameter);
      if (!cal) return report(cal.error());
      auto w = save_calibration(*cal, ca_out);
      if (!w) return report(w.error());
      if (ca_json) {
        std::cout << calibration_to_json(*cal).dump(2) << "\n";
      } else {
        std::printf("calibration written to %s: K = %.4g m^2 (+-%.1f %%), sphere %.1f mm at %.3f m, SNR %.1f dB over %d frames\n",
                    ca_out.c_str(), cal->k_m2, 100.0 * cal->k_rel_uncertainty, cal->sphere_diameter_m * 1e3, cal->range_m,
                    cal->snr_db, cal->frames);
      }
      return 0;
    }
    if (*identify_cmd) {
      identify_request req;
      if (auto e = fill_capture_request(id, req)) return report(*e);
      if (!id_cal.empty()) req.calibration = fs::path(id_cal);
      if (!id_reference.empty()) req.reference = fs::path(id_reference);
      if (!id_geometry.empty()) {
        auto g = geometry_from_text_or_file(id_geometry);
        if (!g) return report({"invalid_argument", g.error()});
        req.geometry = *g;
      }
      req.rag = !id_no_rag;
      if (auto c = load_llm_config(id_llm); !c) return report({"invalid_argument", c.error()});
      req.llm = id_llm.llm;
      req.llm_config = to_llm_settings(id_llm);
      req.kb = to_kb_options(id_kb, id_llm);
      auto r = identify(req);
      if (!r) return report(r.error());
      if (id_json) {
        std::cout << r->json.dump(2) << "\n";
      } else {
        std::cout << format_table(*r->measured) << format_identification(*r);
      }
      return 0;
    }
    if (*kb_cmd) return run_kb(kb_cmds, kbo);
    if (*eval_cmd) return run_eval(ev);
    if (*simulate_cmd) return run_simulate(sim);
    if (*demo_cmd) return run_demo(demo);
  } catch (const std::exception& e) {
    // Third-party code (JSON, filesystem) may throw; the user still gets one clear line.
    return fail_line(std::string("internal: ") + e.what(), 1);
  }
  return 0;
}
