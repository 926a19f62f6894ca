// Simulated datasets (scene_json.hpp write_dataset, write_object_dataset): the scene simulated and
// encoded in the radar's capture layout, with radar.cfg (I/Q order made to agree with the bytes),
// truth, geometry hints, background, calibration sphere and the dataset.json manifest.
#include "llmaterial/sim/scene_json.hpp"

#include <cmath>
#include <complex>
#include <set>
#include <sstream>

#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "scene_json_internal.hpp"

namespace llmaterial::sim {

using pipeline::write_file_atomic;

using nlohmann::json;
namespace fs = std::filesystem;

using detail::expected;
using detail::hint_json;
using detail::num;
using detail::object_to_json;
using detail::pi;
using detail::safe_name;
using detail::unexpected;

namespace {

// Half-power beamwidth of the uniformly weighted azimuth array at boresight (the Δθ of the PRCA,
// conventions.md §3): where |Σ e^{jk·x_v·sin θ}|² falls to half its peak.
double azimuth_hpbw_rad(const dsp::radar_config& cfg) {
  const auto az = cfg.azimuth_channels();
  if (az.size() < 2) return pi;
  const double k = 2 * pi / cfg.derived.wavelength_m;
  auto gain = [&](double th) {
    std::complex<double> s = 0;
    for (int v : az) s += std::polar(1.0, k * cfg.channels[v].x_m * std::sin(th));
    return std::norm(s) / static_cast<double>(az.size() * az.size());
  };
  double lo = 0, hi = 1e-4;
  while (gain(hi) > 0.5 && hi < pi / 2) hi *= 1.2;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (gain(mid) > 0.5 ? lo : hi) = mid;
  }
  return 2 * 0.5 * (lo + hi);
}


// ------------------------------------------------------------------------------------------
// Dataset writing

struct prepared_radar {
  dsp::radar_config cfg;
  dsp::capture_layout layout;
  std::string cfg_text;
};

expected<prepared_radar> prepare_radar(const scene_spec& s, const write_options& o) {
  prepared_radar p;
  dsp::config_options copt;
  copt.antenna.spacing_m = s.antenna_spacing_m;
  auto first = dsp::parse_radar_config(s.cfg_text, s.cfg_source, copt);
  if (!first) return unexpected(first.error().message);
  const dsp::iq_order iq = o.iq.value_or(first->q_first ? dsp::iq_order::q_first : dsp::iq_order::i_first);
  auto text = cfg_with_iq_order(s.cfg_text, iq);
  if (!text) return unexpected(text.error());
  p.cfg_text = *text;
  auto cfg = dsp::parse_radar_config(p.cfg_text, "radar.cfg", copt);
  if (!cfg) return unexpected(cfg.error().message);
  p.cfg = *cfg;
  p.layout = dsp::default_layout(p.cfg);
  p.layout.lanes = o.lanes;
  p.layout.iq = iq;
  return p;
}

json layout_json(const dsp::capture_layout& l) {
  return {{"lanes", l.lanes == dsp::lane_layout::raw ? "raw" : "delaned"},
          {"iq", l.iq == dsp::iq_order::i_first ? "i-first" : "q-first"},
          {"description", dsp::to_string(l)}};
}

class dataset_writer {
 public:
  dataset_writer(const fs::path& dir, dataset_summary& summary) : dir_(dir), summary_(summary) {}

  expected<void> text(const std::string& rel, const std::string& content) { return bytes(rel, content.data(), content.size()); }
  expected<void> json_file(const std::string& rel, const json& j) { return text(rel, j.dump(2) + "\n"); }
  expected<void> bytes(const std::string& rel, const void* data, std::size_t size) {
    const fs::path path = dir_ / rel;
    std::error_code ec;
    fs::create_directories(path.parent_path(), ec);
    if (ec) return unexpected("cannot create " + path.parent_path().string() + ": " + ec.message());
    auto w = write_file_atomic(path, data, size);
    if (!w) return unexpected(w.error());
    summary_.files.push_back(fs::absolute(path, ec));
    return {};
  }

 private:
  fs::path dir_;
  dataset_summary& summary_;
};

struct written_capture {
  dsp::simulation sim;
  std::size_t bytes = 0;
  std::size_t clipped = 0;
};

expected<written_capture> simulate_and_write(const prepared_radar& radar, const dsp::scene& sc, dataset_writer& out,
                                             const std::string& rel, dataset_summary& summary) {
  auto sim = dsp::simulate(radar.cfg, sc);
  if (!sim) return unexpected(sim.error().message);
  written_capture w;
  const auto data = dsp::encode_capture(sim->cube, radar.cfg, radar.layout, &w.clipped);
  if (data.size() != radar.cfg.derived.bytes_per_frame * static_cast<std::size_t>(sc.frames))
    return unexpected(rel + ": the encoder produced " + std::to_string(data.size()) + " bytes, expected " +
                      std::to_string(radar.cfg.derived.bytes_per_frame * sc.frames));
  if (auto r = out.bytes(rel, data.data(), data.size()); !r) return unexpected(r.error());
  w.bytes = data.size();
  summary.simulate_s += sim->elapsed_s;
  if (w.clipped > 0)
    summary.warnings.push_back(rel + ": " + std::to_string(w.clipped) + " components clipped at the int16 rails; lower system_gain");
  w.sim = std::move(*sim);
  return w;
}

// truth.json of a capture: the first object's truth at the top level (what eval compares), all
// objects under "objects", plus ρ = σ/A_r as the paper's pipeline defines it (conventions.md §3).
json capture_truth(const dsp::simulation& sim, const dsp::scene& sc, const prepared_radar& radar, const std::string& capture_rel) {
  const double hpbw = azimuth_hpbw_rad(radar.cfg);
  const double dr = radar.cfg.derived.range_resolution_m;
  json objects = json::array();
  for (std::size_t i = 0; i < sim.truth.size(); ++i) {
    json t = truth_to_json(sim.truth[i]);
    const double ar = dr * sim.truth[i].range_m * hpbw;
    t["reflection_coefficient"] = ar > 0 ? sim.truth[i].rcs_m2 / ar : 0.0;
    t["prca_m2"] = ar;
    t["object"] = object_to_json(sc.objects[i]);
    objects.push_back(t);
  }
  json j = objects.empty() ? json::object() : objects.front();
  j["kind"] = "llmaterial.truth";
  j["version"] = 1;
  j["capture"] = capture_rel;
  j["layout"] = layout_json(radar.layout);
  j["frames"] = sc.frames;
  j["seed"] = sc.seed;
  j["noise_std_counts"] = sc.noise_std_counts;
  j["system_gain"] = sc.system_gain;
  j["azimuth_hpbw_deg"] = hpbw * 180 / pi;
  j["objects"] = objects;
  return j;
}

dsp::scene calibration_scene(const dsp::scene& base, const write_options& o) {
  dsp::scene cal = base;
  cal.objects.clear();
  dsp::scene_object sphere;
  sphere.name = "calibration_sphere";
  dsp::geometry_hint ball;
  ball.shape = dsp::shape_kind::sphere;
  ball.radius_m = o.calibration_diameter_m / 2;
  sphere.shape = dsp::place_for_measurement(ball, o.calibration_range_m, 0.0);
  sphere.mat = dsp::material::pec();
  cal.objects.push_back(sphere);
  cal.seed = base.seed + 2;
  return cal;
}

// Background, calibration, radar.cfg and scene.json: the files every dataset shares.
expected<json> write_shared(const scene_spec& s, const prepared_radar& radar, const write_options& o, dataset_writer& out,
                            dataset_summary& summary) {
  if (auto r = out.text("radar.cfg", radar.cfg_text); !r) return unexpected(r.error());
  scene_spec as_written = s;
  as_written.cfg_text = radar.cfg_text;
  as_written.cfg_source = "radar.cfg";
  if (auto r = out.json_file("scene.json", scene_to_json(as_written)); !r) return unexpected(r.error());
  json manifest{{"kind", "llmaterial.dataset"},
                {"version", 1},
                {"name", s.name},
                {"generator", "llmaterial physical-optics simulator (docs/simulator.md)"},
                {"radar_cfg", "radar.cfg"},
                {"scene", "scene.json"},
                {"layout", layout_json(radar.layout)},
                {"frames", s.scene.frames},
                {"bytes_per_frame", radar.cfg.derived.bytes_per_frame},
                {"noise_std_counts", s.scene.noise_std_counts},
                {"system_gain", s.scene.system_gain},
                {"seed", s.scene.seed},
                {"background", nullptr},
                {"calibration", nullptr}};
  if (o.background) {
    dsp::scene bg = s.scene;
    bg.objects.clear();
    bg.seed = s.scene.seed + 1;
    auto w = simulate_and_write(radar, bg, out, "background.bin", summary);
    if (!w) return unexpected(w.error());
    manifest["background"] = "background.bin";
  }
  if (o.calibration) {
    if (!(o.calibration_diameter_m > 0) || !(o.calibration_range_m > 0.05))
      return unexpected("calibration sphere: diameter and range must be positive");
    const dsp::scene cal = calibration_scene(s.scene, o);
    auto w = simulate_and_write(radar, cal, out, "calibration/sphere.bin", summary);
    if (!w) return unexpected(w.error());
    json t = capture_truth(w->sim, cal, radar, "sphere.bin");
    t["sphere_diameter_m"] = o.calibration_diameter_m;
    t["sigma_cal_m2"] = pi * std::pow(o.calibration_diameter_m / 2, 2);  // conventions.md §3
    if (auto r = out.json_file("calibration/truth.json", t); !r) return unexpected(r.error());
    manifest["calibration"] = {{"capture", "calibration/sphere.bin"},
                               {"truth", "calibration/truth.json"},
                               {"sphere_diameter_m", o.calibration_diameter_m},
                               {"range_m", w->sim.truth.front().range_m}};
  }
  return manifest;
}

void add_truth_warnings(const dsp::simulation& sim, const prepared_radar& radar, dataset_summary& summary) {
  for (const auto& t : sim.truth) {
    if (t.range_m > radar.cfg.derived.max_range_usable_m)
      summary.warnings.push_back(t.name + ": range " + num(t.range_m) + " m is beyond the usable range " +
                                 num(radar.cfg.derived.max_range_usable_m) + " m");
    // The `geometry` normalisation only knows the hint, range and angle (conventions.md §4): it
    // places the body at the radar's height facing −y. Say so when this object differs from that.
    const double assumed = dsp::effective_rcs_m2(dsp::place_for_measurement(t.geometry, t.range_m, t.angle_deg),
                                                 dsp::material::pec(), radar.cfg.derived.wavelength_m);
    if (t.sigma_pec_m2 > 0 && assumed > 0 && std::fabs(10 * std::log10(assumed / t.sigma_pec_m2)) > 1.0)
      summary.warnings.push_back(t.name + ": σ_PEC of the hinted shape placed at the measured range and angle (" + num(assumed) +
                                 " m²) differs from the true σ_PEC (" + num(t.sigma_pec_m2) +
                                 " m²) by more than 1 dB (turned face or raised body): geometry normalisation will be biased");
  }
}

json entry_json(const capture_entry& e, const prepared_radar& radar) {
  return {{"name", e.name},
          {"capture", e.capture},
          {"geometry", e.geometry.empty() ? json(nullptr) : json(e.geometry)},
          {"truth_file", e.truth_file},
          {"layout", layout_json(radar.layout)},
          {"bytes", e.bytes},
          {"material", e.truth.is_object() && e.truth.contains("material") ? e.truth["material"] : json(nullptr)},
          {"category", e.truth.is_object() && e.truth.contains("category") ? e.truth["category"] : json(nullptr)},
          {"truth", e.truth}};
}

}  // namespace

tl::expected<std::string, std::string> cfg_with_iq_order(std::string_view cfg_text, dsp::iq_order iq) {
  std::istringstream in{std::string(cfg_text)};
  std::ostringstream out;
  std::string line;
  bool found = false;
  const bool ends_with_newline = !cfg_text.empty() && cfg_text.back() == '\n';
  bool first = true;
  while (std::getline(in, line)) {
    if (!first) out << '\n';
    first = false;
    std::string body = line;
    const bool cr = !body.empty() && body.back() == '\r';
    if (cr) body.pop_back();
    std::istringstream toks(body);
    std::vector<std::string> t;
    for (std::string tok; toks >> tok;) t.push_back(tok);
    if (!t.empty() && t[0] == "adcbufCfg" && t.size() >= 4) {
      // adcbufCfg <subFrameIdx> <adcOutputFmt> <SampleSwap> <ChanInterleave> <ChirpThreshold> (formats.md §3.2)
      t[3] = iq == dsp::iq_order::q_first ? "1" : "0";
      std::string joined;
      for (const auto& tok : t) joined += (joined.empty() ? "" : " ") + tok;
      out << joined << (cr ? "\r" : "");
      found = true;
    } else {
      out << line;
    }
  }
  if (ends_with_newline) out << '\n';
  if (!found) return unexpected(std::string("radar.cfg has no adcbufCfg line, so the I/Q order of the capture cannot be stated"));
  return out.str();
}

tl::expected<dataset_summary, std::string> write_dataset(const scene_spec& s, const fs::path& out_dir, const write_options& o) {
  dataset_summary summary;
  summary.dir = out_dir;
  auto radar = prepare_radar(s, o);
  if (!radar) return unexpected(radar.error());
  summary.layout = dsp::to_string(radar->layout);
  summary.frames = s.scene.frames;
  summary.bytes_per_frame = radar->cfg.derived.bytes_per_frame;
  dataset_writer out(out_dir, summary);
  auto manifest = write_shared(s, *radar, o, out, summary);
  if (!manifest) return unexpected(manifest.error());

  auto w = simulate_and_write(*radar, s.scene, out, "capture.bin", summary);
  if (!w) return unexpected(w.error());
  add_truth_warnings(w->sim, *radar, summary);
  capture_entry e;
  e.name = s.name;
  e.capture = "capture.bin";
  e.truth_file = "truth.json";
  e.bytes = w->bytes;
  e.clipped = w->clipped;
  json truth = capture_truth(w->sim, s.scene, *radar, "capture.bin");
  if (auto r = out.json_file("truth.json", truth); !r) return unexpected(r.error());
  if (!s.scene.objects.empty()) {
    e.geometry = "geometry.json";
    if (auto r = out.json_file("geometry.json", hint_json(s.scene.objects.front())); !r)
      return unexpected(r.error());
    e.truth = truth;
    e.truth.erase("objects");  // the manifest keeps one copy per capture
  }
  summary.captures.push_back(e);
  (*manifest)["captures"] = json::array({entry_json(e, *radar)});
  if (auto r = out.json_file("dataset.json", *manifest); !r) return unexpected(r.error());
  return summary;
}

tl::expected<dataset_summary, std::string> write_object_dataset(const scene_spec& s, const fs::path& out_dir,
                                                                const write_options& o) {
  std::set<std::string> names;
  for (std::size_t i = 0; i < s.scene.objects.size(); ++i) {
    const auto& n = s.scene.objects[i].name;
    if (!safe_name(n)) return unexpected("scene.objects[" + std::to_string(i) + "].name '" + n + "' cannot name a directory");
    if (!names.insert(n).second) return unexpected("scene.objects[" + std::to_string(i) + "].name '" + n + "' is used twice");
  }
  dataset_summary summary;
  summary.dir = out_dir;
  auto radar = prepare_radar(s, o);
  if (!radar) return unexpected(radar.error());
  summary.layout = dsp::to_string(radar->layout);
  summary.frames = s.scene.frames;
  summary.bytes_per_frame = radar->cfg.derived.bytes_per_frame;
  dataset_writer out(out_dir, summary);
  auto manifest = write_shared(s, *radar, o, out, summary);
  if (!manifest) return unexpected(manifest.error());

  json captures = json::array();
  for (std::size_t i = 0; i < s.scene.objects.size(); ++i) {
    dsp::scene one = s.scene;
    one.objects = {s.scene.objects[i]};
    one.seed = s.scene.seed + 16 + i;
    const std::string dir = "objects/" + s.scene.objects[i].name + "/";
    auto w = simulate_and_write(*radar, one, out, dir + "capture.bin", summary);
    if (!w) return unexpected(w.error());
    add_truth_warnings(w->sim, *radar, summary);
    json truth = capture_truth(w->sim, one, *radar, "capture.bin");
    if (auto r = out.json_file(dir + "truth.json", truth); !r) return unexpected(r.error());
    if (auto r = out.json_file(dir + "geometry.json", hint_json(one.objects.front())); !r)
      return unexpected(r.error());
    capture_entry e;
    e.name = s.scene.objects[i].name;
    e.capture = dir + "capture.bin";
    e.geometry = dir + "geometry.json";
    e.truth_file = dir + "truth.json";
    e.bytes = w->bytes;
    e.clipped = w->clipped;
    e.truth = truth;
    e.truth.erase("objects");
    captures.push_back(entry_json(e, *radar));
    summary.captures.push_back(std::move(e));
  }
  (*manifest)["captures"] = captures;
  if (auto r = out.json_file("dataset.json", *manifest); !r) return unexpected(r.error());
  return summary;
}

}  // namespace llmaterial::sim
