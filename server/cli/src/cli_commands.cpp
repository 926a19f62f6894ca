#include "llmaterial/server/cli_commands.hpp"

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdio>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "llmaterial/server/identify.hpp"
#include "llmaterial/server/json_shapes.hpp"
#include "llmaterial/server/pipeline.hpp"
#include "llmaterial/server/scene_json.hpp"

namespace llmaterial::server {

namespace fs = std::filesystem;
using nlohmann::json;

int fail_line(const std::string& message, int code) {
  std::cerr << "llmaterial: error: " << message << "\n";
  return code;
}

int fail_with(const pipeline_error& e) {
  if (e.kind == "internal") return fail_line(e.message, 1);
  if (e.kind == "no_target") return fail_line(e.message, 3);
  return fail_line(e.message, 2);
}

namespace {

tl::expected<write_options, std::string> make_write_options(const std::string& layout, const std::string& iq) {
  write_options w;
  auto l = lane_layout_from_string(layout);
  if (!l) return tl::unexpected("--layout must be raw or delaned (got '" + layout + "')");
  w.lanes = *l;
  if (!iq.empty()) {
    auto q = iq_order_from_string(iq);
    if (!q) return tl::unexpected("--iq must be i-first or q-first (got '" + iq + "')");
    w.iq = *q;
  }
  return w;
}

std::string fmt(double v, int prec) {
  std::ostringstream os;
  os << std::setprecision(prec) << v;
  return os.str();
}

std::string fmt_opt(const json& v, int prec) { return v.is_number() ? fmt(v.get<double>(), prec) : "—"; }

}  // namespace

void add_simulate_options(CLI::App* cmd, simulate_cli& o) {
  auto* scene = cmd->add_option("--scene", o.scene, "scene JSON (see docs/simulator.md)");
  auto* preset = cmd->add_option("--preset", o.preset, "built-in scene: paper, thick or calibration");
  scene->excludes(preset);
  preset->excludes(scene);
  cmd->add_option("--out", o.out, "output directory")->required();
  cmd->add_option("--layout", o.layout, "byte layout of the written captures")->check(CLI::IsMember({"raw", "delaned"}))->capture_default_str();
  cmd->add_option("--iq", o.iq, "I/Q order (default: the config's adcbufCfg SampleSwap)")->check(CLI::IsMember({"i-first", "q-first"}));
  cmd->add_option("--frames", o.frames, "frames per capture (default: the scene's)");
  cmd->add_option("--seed", o.seed, "random seed (default: the scene's)");
  cmd->add_option("--noise-std", o.noise_std, "thermal noise std of I and Q in ADC counts (default: the scene's)");
  cmd->add_flag("--per-object", o.per_object, "one capture per object under objects/<name>/ (default for presets)");
  cmd->add_flag("--no-background", o.no_background, "do not write background.bin");
  cmd->add_flag("--no-calibration", o.no_calibration, "do not write calibration/sphere.bin");
  cmd->add_flag("--json", o.json, "print a JSON summary");
}

void add_demo_options(CLI::App* cmd, demo_cli& o) {
  cmd->add_option("--out", o.out, "where to write the simulated dataset (default: a new temporary directory)");
  cmd->add_option("--layout", o.layout, "byte layout of the simulated captures")->check(CLI::IsMember({"raw", "delaned"}))->capture_default_str();
  cmd->add_option("--preset", o.preset, "built-in scene: paper (the seven objects) or thick (solid dielectrics)")->capture_default_str();
  cmd->add_flag("--json", o.json, "print every analysis as JSON lines");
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

int run_demo(const demo_cli& o) {
  fs::path dir = o.out;
  if (dir.empty()) {
    char tmpl[] = "/tmp/llmaterial-demo-XXXXXX";
    if (!mkdtemp(tmpl)) return fail_line("cannot create a temporary directory under /tmp");
    dir = tmpl;
  }
  auto spec = preset_scene(o.preset);
  if (!spec) return fail_line(spec.error());
  auto w = make_write_options(o.layout, "");
  if (!w) return fail_line(w.error());
  std::cerr << "demo: simulating preset '" << o.preset << "' into " << dir.string() << " ...\n";
  auto ds = write_object_dataset(*spec, dir, *w);
  if (!ds) return fail_line(ds.error());

  capture_request cal_req;
  cal_req.capture = dir / "calibration" / "sphere.bin";
  cal_req.cfg = dir / "radar.cfg";
  cal_req.background = dir / "background.bin";
  auto cal = calibrate(cal_req, w->calibration_diameter_m);
  if (!cal) return fail_line("calibration: " + cal.error().message);
  const fs::path cal_path = dir / "calibration.json";
  if (auto s = save_calibration(*cal, cal_path); !s) return fail_line(s.error().message);
  std::cerr << "demo: calibrated K = " << fmt(cal->k_m2, 4) << " m^2 from the 63 mm sphere at " << fmt(cal->range_m, 4)
            << " m (SNR " << fmt(cal->snr_db, 3) << " dB)\n\n";

  if (!o.json) {
    std::printf("%-15s %-19s %7s %7s %6s %9s %9s %6s %6s %6s %6s  %-26s %s\n", "object", "material (truth)", "range_m", "angle",
                "snr_dB", "rcs_m2", "truth", "Gamma", "truth", "eps_r", "truth", "identified (builtin + RAG)", "flags");
  }
  // A knowledge base beside the dataset: the shipped documents, embedded with the built-in embedder.
  kb_options ko;
  ko.db = dir / "kb.sqlite";
  auto kb = open_knowledge_base(ko);
  if (!kb) std::cerr << "demo: knowledge base unavailable (" << kb.error().message << "); measuring only\n";
  int failures = 0, correct = 0;
  for (const auto& c : ds->captures) {
    analyze_request req;
    req.capture = dir / c.capture;
    req.cfg = cal_req.cfg;
    req.background = cal_req.background;
    req.calibration = cal_path;
    if (!c.geometry.empty()) {
      auto g = geometry_from_text_or_file((dir / c.geometry).string());
      if (!g) return fail_line(g.error());
      req.geometry = *g;
    }
    auto a = analyze(req);
    if (!a) {
      ++failures;
      std::printf("%-15s error: %s\n", c.name.c_str(), a.error().message.c_str());
      continue;
    }
    if (o.json) {
      json line = a->json;
      line["truth"] = c.truth;
      std::cout << line.dump() << "\n";
      continue;
    }
    const json& p = a->json["parameters"];
    const json& t = c.truth;
    std::string flags;
    for (auto& [k, v] : a->json["flags"].items()) {
      if (v.is_boolean() && v.get<bool>() && k != "calibrated" && k != "background_subtracted") flags += (flags.empty() ? "" : ",") + k;
    }
    std::string verdict = "-";
    if (kb) {
      identify_request ireq;
      ireq.rag = true;
      auto id = identify_analysis(&*kb, a->json, ireq);
      if (id) {
        const bool ok = id->id.category == t.value("category", std::string());
        if (ok) ++correct;
        verdict = std::string(ok ? "ok " : "NO ") + id->id.material + " (" + id->id.category + ")";
      } else {
        verdict = "error: " + id.error().message;
      }
    }
    std::printf("%-15s %-19s %7s %7s %6s %9s %9s %6s %6s %6s %6s  %-26s %s\n", c.name.c_str(),
                t.value("material", std::string("?")).c_str(), fmt_opt(p["range_m"], 4).c_str(), fmt_opt(p["angle_deg"], 3).c_str(),
                fmt_opt(p["snr_db"], 3).c_str(), fmt_opt(p["rcs_m2"], 3).c_str(), fmt_opt(t.value("rcs_m2", json()), 3).c_str(),
                fmt_opt(p["fresnel_coefficient"], 3).c_str(), fmt_opt(t.value("fresnel_coefficient", json()), 3).c_str(),
                fmt_opt(p["relative_permittivity"], 3).c_str(), fmt_opt(t.value("relative_permittivity", json()), 3).c_str(),
                verdict.c_str(), flags.c_str());
  }
  if (!o.json && kb) {
    std::printf("\nidentified %d of %zu objects by category with the built-in reasoner and the shipped knowledge base\n", correct,
                ds->captures.size());
  }
  if (!o.json) {
    std::printf("\nCaptures, radar.cfg, calibration.json, kb.sqlite and truth are in %s; try\n  llmaterial identify %s --cfg %s --calibration %s --background %s --geometry %s --kb %s\n  llmaterial eval %s --kb %s\n",
                dir.string().c_str(), (dir / ds->captures.front().capture).string().c_str(), cal_req.cfg.string().c_str(),
                cal_path.string().c_str(), cal_req.background->string().c_str(),
                (dir / ds->captures.front().geometry).string().c_str(), (dir / "kb.sqlite").string().c_str(),
                dir.string().c_str(), (dir / "kb.sqlite").string().c_str());
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace llmaterial::server
