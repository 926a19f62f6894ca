// `llmaterial analyze`: the eight parameters of the object in a capture.
#include <CLI/CLI.hpp>

#include <iostream>

#include "llmaterial/cli/commands.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"

namespace llmaterial::cli {

namespace fs = std::filesystem;
using pipeline::error_kind;

void add_analyze_options(CLI::App* cmd, analyze_cli& o) {
  add_capture_options(cmd, o.capture);
  cmd->add_option("--calibration", o.calibration, "calibration JSON from `llmaterial calibrate` (needed for sigma, rho, Gamma_f, eps_r)");
  cmd->add_option("--geometry", o.geometry, "shape hint: inline JSON or a file, e.g. {\"shape\":\"cylinder\",\"radius_m\":0.035,\"height_m\":0.2}")->check(non_empty());
  cmd->add_option("--reference", o.reference, "capture of a metal object of the same shape at about the same range");
}

pipeline::result<analyze_inputs> load_analyze_inputs(const analyze_cli& o) {
  analyze_inputs a;
  auto measure = to_measure_options(o.capture);
  if (!measure) return tl::unexpected(measure.error());
  auto in = load_inputs(o.capture);
  if (!in) return tl::unexpected(in.error());
  a.in = std::move(*in);
  a.options.measure = std::move(*measure);
  if (!o.calibration.empty()) {
    auto c = pipeline::read_calibration(o.calibration);
    if (!c) return tl::unexpected(c.error());
    a.options.calibration = std::move(*c);
    a.options.calibration_name = o.calibration;
  }
  if (!o.reference.empty()) {
    auto r = pipeline::read_capture(o.reference);
    if (!r) return tl::unexpected(r.error());
    a.reference = std::move(*r);
  }
  if (!o.geometry.empty()) {
    auto g = pipeline::geometry_from_text_or_file(o.geometry);
    if (!g) return pipeline::fail(error_kind::invalid_argument, g.error());
    a.options.geometry = *g;
  }
  a.options.maps = !o.maps.empty();
  return a;
}

namespace {
// The pointers into `a` are taken after `a` has its final address.
void bind(analyze_inputs& a) {
  a.options.background = a.in.background ? &*a.in.background : nullptr;
  a.options.reference = a.reference ? &*a.reference : nullptr;
}
}  // namespace

int run_analyze(const analyze_cli& o) {
  auto a = load_analyze_inputs(o);
  if (!a) return fail_with(a.error());
  bind(*a);
  auto r = pipeline::analyze(a->in.cfg, a->in.capture, a->options);
  if (!r) return fail_with(r.error());
  nlohmann::json j = pipeline::analysis_to_json(*r);
  if (!o.maps.empty()) {
    if (auto w = pipeline::write_maps(o.maps, *r->maps); !w) return fail_with(w.error());
    j["capture"]["maps_dir"] = o.maps;
  }
  if (o.json) std::cout << j.dump(2) << "\n";
  else std::cout << pipeline::format_table(*r);
  return 0;
}

pipeline::result<pipeline::analysis> analyze_from(analyze_inputs& a) {
  bind(a);
  return pipeline::analyze(a.in.cfg, a.in.capture, a.options);
}

}  // namespace llmaterial::cli
