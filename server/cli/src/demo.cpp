// `llmaterial demo`: simulate, calibrate, measure and identify the paper's objects.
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
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/sim/demo_dataset.hpp"
#include "llmaterial/sim/scene_json.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace llmaterial::sim;

namespace {

std::string fmt_opt(const json& v, int prec) { return v.is_number() ? fmt(v.get<double>(), prec) : "—"; }

}  // namespace

void add_demo_options(CLI::App* cmd, demo_cli& o) {
  cmd->add_option("--out", o.out, "where to write the simulated dataset (default: a new temporary directory)");
  cmd->add_option("--layout", o.layout, "byte layout of the simulated captures")->check(CLI::IsMember({"raw", "delaned"}))->capture_default_str();
  cmd->add_option("--preset", o.preset, "built-in scene: paper (the seven objects) or thick (solid dielectrics)")->capture_default_str();
  cmd->add_flag("--json", o.json, "print every analysis as JSON lines");
}

int run_demo(const demo_cli& o) {
  fs::path dir = o.out;
  if (dir.empty()) {
    char tmpl[] = "/tmp/llmaterial-demo-XXXXXX";
    if (!mkdtemp(tmpl)) return fail_line("cannot create a temporary directory under /tmp");
    dir = tmpl;
  }
  auto w = make_write_options(o.layout, "");
  if (!w) return fail_line(w.error());
  std::cerr << "demo: simulating preset '" << o.preset << "' into " << dir.string() << " ...\n";
  auto demo = prepare_demo(dir, o.preset, *w);
  if (!demo) return fail_with(demo.error());
  const auto& cal = demo->calibration;
  std::cerr << "demo: calibrated K = " << fmt(cal.k_m2, 4) << " m^2 from the 63 mm sphere at " << fmt(cal.range_m, 4)
            << " m (SNR " << fmt(cal.snr_db, 3) << " dB)\n\n";
  auto background = pipeline::read_capture(demo->background_path);
  if (!background) return fail_with(background.error());

  if (!o.json) {
    std::printf("%-15s %-19s %7s %7s %6s %9s %9s %6s %6s %6s %6s  %-26s %s\n", "object", "material (truth)", "range_m", "angle",
                "snr_dB", "rcs_m2", "truth", "Gamma", "truth", "eps_r", "truth", "identified (builtin + RAG)", "flags");
  }
  // A knowledge base beside the dataset: the shipped documents, embedded with the built-in embedder.
  auto kb = pipeline::open_knowledge_base(dir / "kb.sqlite", rag::make_builtin_embedder());
  if (!kb) std::cerr << "demo: knowledge base unavailable (" << kb.error().text() << "); measuring only\n";
  const auto reason = pipeline::builtin_reasoner();
  const auto& ds = demo->summary;
  int failures = 0, correct = 0;
  for (const auto& c : ds.captures) {
    auto capture = pipeline::read_capture(dir / c.capture);
    if (!capture) return fail_with(capture.error());
    pipeline::analyze_options req;
    req.background = &*background;
    req.calibration = cal;
    req.calibration_name = demo->calibration_path.string();
    if (!c.geometry.empty()) {
      auto g = pipeline::geometry_from_text_or_file((dir / c.geometry).string());
      if (!g) return fail_line(g.error());
      req.geometry = *g;
    }
    auto a = pipeline::analyze(demo->cfg, *capture, req);
    if (!a) {
      ++failures;
      std::printf("%-15s error: %s\n", c.name.c_str(), a.error().text().c_str());
      continue;
    }
    const json aj = pipeline::analysis_to_json(*a);
    if (o.json) {
      json line = aj;
      line["truth"] = c.truth;
      std::cout << line.dump() << "\n";
      continue;
    }
    const json& p = aj["parameters"];
    const json& t = c.truth;
    std::string flags;
    for (auto& [k, v] : aj["flags"].items()) {
      if (v.is_boolean() && v.get<bool>() && k != "calibrated" && k != "background_subtracted") flags += (flags.empty() ? "" : ",") + k;
    }
    std::string verdict = "-";
    if (kb) {
      auto id = pipeline::identify(*a, &*kb, {}, reason);
      if (id) {
        const bool ok = id->id.category == t.value("category", std::string());
        if (ok) ++correct;
        verdict = std::string(ok ? "ok " : "NO ") + id->id.material + " (" + id->id.category + ")";
      } else {
        verdict = "error: " + id.error().text();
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
                ds.captures.size());
  }
  if (!o.json) {
    std::printf("\nCaptures, radar.cfg, calibration.json, kb.sqlite and truth are in %s; try\n  llmaterial identify %s --cfg %s --calibration %s --background %s --geometry %s --kb %s\n  llmaterial eval %s --kb %s\n",
                dir.string().c_str(), (dir / ds.captures.front().capture).string().c_str(), demo->cfg_path.string().c_str(),
                demo->calibration_path.string().c_str(), demo->background_path.string().c_str(),
                (dir / ds.captures.front().geometry).string().c_str(), (dir / "kb.sqlite").string().c_str(),
                dir.string().c_str(), (dir / "kb.sqlite").string().c_str());
  }
  return failures == 0 ? 0 : 1;
}

}  // namespace llmaterial::cli
