// `llmaterial simulate`: scenes → captures + radar.cfg + truth.json.
#include "llmaterial/cli/commands.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "llmaterial/pipeline/identify.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/analyze.hpp"
#include "llmaterial/sim/scene_json.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace llmaterial::sim;

tl::expected<write_options, std::string> make_write_options(const std::string& layout, const std::string& iq) {
  write_options w;
  auto l = pipeline::lane_layout_from_string(layout);
  if (!l) return tl::unexpected("--layout must be raw or delaned (got '" + layout + "')");
  w.lanes = *l;
  if (!iq.empty()) {
    auto q = pipeline::iq_order_from_string(iq);
    if (!q) return tl::unexpected("--iq must be i-first or q-first (got '" + iq + "')");
    w.iq = *q;
  }
  return w;
}

void add_simulate_options(CLI::App* cmd, simulate_cli& o) {
  auto* scene = cmd->add_option("--scene", o.scene, "scene JSON (see docs/simulator.md)");
  auto* preset = cmd->add_option("--preset", o.preset, "built-in scene: paper, thick or calibration");
  scene->excludes(preset);
  preset->excludes(scene);
  cmd->add_option("--out", o.out, "output directory")->required();
  cmd->add_option("--layout", o.layout, "byte layout of the written captures")->check(CLI::IsMember({"raw", "delaned"}))->capture_default_str();
  cmd->add_option("--iq", o.iq, "I/Q order (default: the config's adcbufCfg SampleSwap)")->check(CLI::IsMember({"i-first", "q-first"}));
  cmd->add_option("--frames", o.frames, "frames per capture (default: the scene's)")->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", o.seed, "random seed (default: the scene's)");
  cmd->add_option("--noise-std", o.noise_std, "thermal noise std of I and Q in ADC counts (default: the scene's)")->check(finite_number(0, 1e6));
  cmd->add_flag("--per-object", o.per_object, "one capture per object under objects/<name>/ (default for presets)");
  cmd->add_flag("--no-background", o.no_background, "do not write background.bin");
  cmd->add_flag("--no-calibration", o.no_calibration, "do not write calibration/sphere.bin");
  cmd->add_flag("--json", o.json, "print a JSON summary");
}

int run_simulate(const simulate_cli& o) {
  if (o.scene.empty() && o.preset.empty()) return fail_line("simulate needs --scene FILE or --preset NAME (" + [] {
    std::string s;
    for (const auto& n : preset_names()) s += (s.empty() ? "" : ", ") + n;
    return s;
  }() + ")");
  auto spec = o.scene.empty() ? preset_scene(o.preset) : scene_from_file(o.scene);
  if (!spec) return fail_line(spec.error());
  if (o.frames != 0) {
    if (o.frames < 1) return fail_line("--frames must be >= 1");
    spec->scene.frames = o.frames;
  }
  if (o.seed >= 0) spec->scene.seed = static_cast<std::uint64_t>(o.seed);
  if (o.noise_std >= 0) spec->scene.noise_std_counts = o.noise_std;
  auto w = make_write_options(o.layout, o.iq);
  if (!w) return fail_line(w.error());
  w->background = !o.no_background;
  w->calibration = !o.no_calibration;
  const bool per_object = o.per_object || !o.preset.empty();
  auto summary = per_object ? write_object_dataset(*spec, o.out, *w) : write_dataset(*spec, o.out, *w);
  if (!summary) return fail_line(summary.error());
  if (o.json) {
    json caps = json::array();
    for (const auto& c : summary->captures) caps.push_back({{"name", c.name}, {"capture", c.capture}, {"truth", c.truth}});
    std::cout << json{{"dir", summary->dir.string()}, {"layout", summary->layout}, {"frames", summary->frames},
                      {"captures", caps}, {"warnings", summary->warnings}, {"simulate_s", summary->simulate_s}}
                     .dump(2)
              << "\n";
  } else {
    std::printf("wrote %zu capture(s) to %s (%s, %d frames, %.2f s simulating)\n", summary->captures.size(),
                summary->dir.string().c_str(), summary->layout.c_str(), summary->frames, summary->simulate_s);
    for (const auto& c : summary->captures) std::printf("  %s\n", c.capture.c_str());
    for (const auto& wmsg : summary->warnings) std::printf("warning: %s\n", wmsg.c_str());
  }
  return 0;
}

}  // namespace llmaterial::cli
