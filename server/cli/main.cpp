// The `llmaterial` command line (conventions.md §6). Thin: parse options, dispatch to the
// subcommand's run_* (cli/src/<subcommand>.cpp). Every failure ends as one line on stderr and a
// non-zero exit code, never a stack trace.
#include <CLI/CLI.hpp>

#include <string>

#include "llmaterial/cli/commands.hpp"

using namespace llmaterial::cli;

int main(int argc, char** argv) {
  CLI::App app{"LLMaterial: what is this object made of? Radar (TI IWR6843ISK + DCA1000) material identification."};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("llmaterial ") + LLMATERIAL_VERSION);

  analyze_cli an;
  auto* analyze_cmd = app.add_subcommand("analyze", "measure the eight parameters of the object in a capture");
  add_analyze_options(analyze_cmd, an);
  analyze_cmd->add_option("--maps", an.maps, "write range-Doppler and range-azimuth maps (PNG, .npy, CSV) to this directory");
  analyze_cmd->add_flag("--json", an.json, "print the contract JSON instead of a table");

  calibrate_cli ca;
  auto* calibrate_cmd = app.add_subcommand("calibrate", "derive the radar constant K from a metal-sphere capture");
  add_calibrate_options(calibrate_cmd, ca);

  identify_cli id;
  auto* identify_cmd = app.add_subcommand("identify", "measure the object and name its material (retrieval + reasoning, with citations)");
  add_identify_options(identify_cmd, id);

  kb_command_cli kbo;
  auto* kb_cmd = app.add_subcommand("kb", "manage the knowledge base (add, list, remove, search, reindex)");
  const auto kb_cmds = add_kb_commands(kb_cmd, kbo);

  eval_cli ev;
  auto* eval_cmd = app.add_subcommand("eval", "identify every object of a simulated dataset with and without RAG (ablation table)");
  add_eval_options(eval_cmd, ev);

  simulate_cli sim;
  auto* simulate_cmd = app.add_subcommand("simulate", "write simulated DCA1000 captures (scene JSON or --preset) with truth.json");
  add_simulate_options(simulate_cmd, sim);

  demo_cli demo;
  auto* demo_cmd = app.add_subcommand("demo", "simulate the paper's seven objects, calibrate and measure them all");
  add_demo_options(demo_cmd, demo);

  serve_cli serve;
  auto* serve_cmd = app.add_subcommand("serve", "run the daemon: REST API, WebSocket events and the dashboard");
  add_serve_options(serve_cmd, serve);

  emulate_cli emu;
  auto* emulate_cmd = app.add_subcommand("emulate", "emulate a DCA1000 (UDP) and the radar's CLI (pty) streaming a capture: the live path without hardware");
  add_emulate_options(emulate_cmd, emu);

  record_cli rec;
  auto* record_cmd = app.add_subcommand("record", "record a DCA1000 capture to a .bin file with a loss report (no mmWave Studio needed)");
  add_record_options(record_cmd, rec);

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {  // --help, --help-all, --version
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // Bad command line: one line in the same shape as every other error, exit code 2.
    return fail_line(std::string(e.what()) + " (see llmaterial --help)");
  }

  try {
    if (*analyze_cmd) return run_analyze(an);
    if (*calibrate_cmd) return run_calibrate(ca);
    if (*identify_cmd) return run_identify(id);
    if (*kb_cmd) return run_kb(kb_cmds, kbo);
    if (*eval_cmd) return run_eval(ev);
    if (*simulate_cmd) return run_simulate(sim);
    if (*demo_cmd) return run_demo(demo);
    if (*serve_cmd) return run_serve(serve);
    if (*emulate_cmd) return run_emulate(emu);
    if (*record_cmd) return run_record(rec);
  } catch (const std::exception& e) {
    // Third-party code (JSON, filesystem) may throw; the user still gets one clear line.
    return fail_line(std::string("internal: ") + e.what(), 1);
  }
  return 0;
}
