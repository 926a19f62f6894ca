#include "llmaterial/server/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <sstream>

#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/physical_optics.hpp"
#include "llmaterial/server/files.hpp"
#include "llmaterial/server/image_io.hpp"
#include "llmaterial/server/json_shapes.hpp"

namespace llmaterial::server {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

pipeline_error from_dsp(const dsp::error& e, const std::string& context = {}) {
  return pipeline_error{dsp::to_string(e.kind), context.empty() ? e.message : context + ": " + e.message};
}

tl::unexpected<pipeline_error> io_error(std::string message) {
  return tl::unexpected(pipeline_error{"io", std::move(message)});
}

std::string utc_now() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::ostringstream os;
  os << std::put_time(&tm, "%Y-%m-%dT%H:%M:%SZ");
  return os.str();
}

dsp::target_stats to_stats(const dsp::target_measurement& m, const dsp::decode_report& report) {
  dsp::target_stats s;
  s.range_m = m.range_m;
  s.range_std_m = m.range_std_m;
  s.angle_deg = m.angle_deg;
  s.angle_std_deg = m.angle_std_deg;
  s.velocity_mps = m.velocity_mps;
  s.velocity_std_mps = m.velocity_std_mps;
  s.snr_linear = m.snr_linear;
  s.snr_std_linear = m.snr_std_linear;
  s.frames = m.frames;
  s.noise_cells = m.noise_cells;
  s.integrated_samples = m.integrated_samples;
  s.azimuth_elements = m.azimuth_elements;
  s.clipped_fraction = report.total_components
                           ? static_cast<double>(report.clipped_samples) / static_cast<double>(report.total_components)
                           : 0.0;
  s.at_fov_edge = m.at_fov_edge || m.at_window_edge;
  return s;
}

json layout_json(const dsp::capture_layout& l) {
  return json{{"lanes", l.lanes == dsp::lane_layout::raw ? "raw" : "delaned"},
              {"iq", l.iq == dsp::iq_order::i_first ? "i-first" : "q-first"},
              {"num_lanes", l.num_lanes},
              {"interleaved", l.interleaved},
              {"name", dsp::to_string(l)}};
}

json capture_json(const loaded_capture& c, const fs::path& path) {
  const auto& r = c.decoded.report;
  json files = json::array();
  for (const auto& f : c.files) files.push_back(f.string());
  json j{{"file", path.string()},
         {"files", files},
         {"bytes", r.bytes_in},
         {"frames", r.frames},
         {"layout", layout_json(r.layout)},
         {"dropped_bytes", r.dropped_bytes},
         {"dropped_chirps", r.dropped_chirps},
         {"truncated_chirp", r.truncated_chirp},
         {"framed_records", r.framed_records},
         {"lost_bytes", r.lost_bytes},
         {"clipped_samples", r.clipped_samples},
         {"warnings", r.warnings},
         {"config",
          {{"source", c.cfg.source},
           {"fingerprint", c.cfg.fingerprint()},
           {"start_freq_hz", c.cfg.derived.start_freq_hz},
           {"slope_hz_per_s", c.cfg.derived.slope_hz_per_s},
           {"range_resolution_m", c.cfg.derived.range_resolution_m},
           {"wavelength_m", c.cfg.derived.wavelength_m},
           {"virtual_channels", c.cfg.derived.num_virtual},
           {"loops", c.cfg.derived.num_loops},
           {"samples", c.cfg.derived.num_samples},
           {"warnings", c.cfg.warnings}}}};
  if (c.detection) {
    json hyps = json::array();
    for (const auto& h : c.detection->hypotheses) {
      hyps.push_back({{"layout", dsp::to_string(h.layout)}, {"image_rejection_db", h.image_rejection_db}, {"score", h.score}});
    }
    j["layout_detection"] = {{"verdict", c.detection->verdict},
                             {"margin_db", c.detection->margin_db},
                             {"confident", c.detection->confident},
                             {"hypotheses", hyps}};
  }
  return j;
}

struct measured {
  loaded_capture capture;
  dsp::target_measurement target;
  std::optional<dsp::background_model> background;
};

dsp::target_options effective_options(const capture_request& req) {
  dsp::target_options o = req.processing;
  o.window = req.window;
  return o;
}

// decode → background model → target over all frames: shared by analyze, calibrate and the
// reference capture, so all three see identical processing.
pipeline_result<measured> measure_capture(const fs::path& path, const capture_request& req, const dsp::radar_config& cfg,
                                          const std::optional<dsp::background_model>& bg_in, bool is_reference = false) {
  auto cap = load_capture(path, cfg, req.layout);
  if (!cap) return tl::unexpected(cap.error());
  measured m{std::move(*cap), {}, bg_in};
  const auto opts = effective_options(req);
  if (!m.background && req.background) {
    auto bg = load_capture(*req.background, cfg, req.layout);
    if (!bg) return tl::unexpected(pipeline_error{bg.error().kind, "background: " + bg.error().message});
    auto model = dsp::build_background_model(bg->decoded.cube, cfg, opts.processing.range_window);
    if (!model) return tl::unexpected(from_dsp(model.error(), "background " + req.background->string()));
    m.background = std::move(*model);
  }
  const dsp::target_hint* hint = (req.hint && !is_reference) ? &*req.hint : nullptr;
  auto t = dsp::measure_target(m.capture.decoded.cube, cfg, opts, m.background ? &*m.background : nullptr, hint);
  if (!t) return tl::unexpected(from_dsp(t.error(), path.string()));
  m.target = std::move(*t);
  return m;
}

pipeline_result<void> write_maps(const fs::path& dir, const measured& m, const dsp::radar_config& cfg,
                                 const dsp::target_options& opts) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error("cannot create maps directory " + dir.string() + ": " + ec.message());
  auto proc = dsp::frame_processor::create(cfg, opts.processing);
  if (!proc) return tl::unexpected(from_dsp(proc.error()));
  if (m.background) {
    auto r = proc->set_background(*m.background);
    if (!r) return tl::unexpected(from_dsp(r.error()));
  }
  const auto& cube = m.capture.decoded.cube;
  auto r = proc->process(cube.frame(cube.frames - 1));
  if (!r) return tl::unexpected(from_dsp(r.error()));
  proc->compute_ra_map(m.target.cell.doppler_bin);
  auto to_map = [](const dsp::power_map& p, std::span<const double> rows, std::span<const double> cols,
                   std::string rl, std::string cl) {
    map2d out;
    out.rows = p.rows;
    out.cols = p.cols;
    out.values = p.values;
    out.row_axis.assign(rows.begin(), rows.end());
    out.col_axis.assign(cols.begin(), cols.end());
    out.row_label = std::move(rl);
    out.col_label = std::move(cl);
    return out;
  };
  const map2d rd = to_map(proc->rd_map(), proc->range_axis_m(), proc->velocity_axis_mps(), "range_m", "velocity_mps");
  const map2d ra = to_map(proc->ra_map(), proc->range_axis_m(), proc->angle_axis_deg(), "range_m", "angle_deg");
  for (const auto& [name, map] : {std::pair{"rd_map", &rd}, std::pair{"ra_map", &ra}}) {
    for (auto res : {write_heatmap_png(dir / (std::string(name) + ".png"), *map), write_npy(dir / (std::string(name) + ".npy"), *map),
                     write_csv(dir / (std::string(name) + ".csv"), *map)}) {
      if (!res) return io_error(res.error());
    }
  }
  return {};
}

json target_json(const dsp::target_measurement& t) {
  json dets = json::array();
  for (const auto& d : t.detections) {
    dets.push_back({{"range_m", d.range_m}, {"velocity_mps", d.velocity_mps},
                    {"angle_deg", d.angle_valid ? json(d.angle_deg) : json(nullptr)},
                    {"power_db", 10.0 * std::log10(std::max(1e-30, static_cast<double>(d.power)))}});
  }
  return json{{"range_bin", t.cell.range_bin},
              {"doppler_bin", t.cell.doppler_bin},
              {"is_static", t.is_static},
              {"angle_capon_deg", t.angle_capon_deg},
              {"angle_bartlett_deg", t.angle_bartlett_deg},
              {"noise_cells", t.noise_cells},
              {"noise_fallback", t.noise_fallback},
              {"peak_adc_amplitude", t.peak_adc_amplitude},
              {"background_subtracted", t.background_subtracted},
              {"hint_used", t.hint_used},
              {"frames", t.frames},
              {"detections", dets}};
}

}  // namespace

std::optional<dsp::lane_layout> lane_layout_from_string(const std::string& s) {
  if (s == "raw") return dsp::lane_layout::raw;
  if (s == "delaned") return dsp::lane_layout::delaned;
  return std::nullopt;
}

std::optional<dsp::iq_order> iq_order_from_string(const std::string& s) {
  if (s == "i-first") return dsp::iq_order::i_first;
  if (s == "q-first") return dsp::iq_order::q_first;
  return std::nullopt;
}

pipeline_result<dsp::radar_config> load_config(const fs::path& path) {
  auto text = read_text_file(path);
  if (!text) return io_error(text.error());
  auto cfg = dsp::parse_radar_config(*text, path.string());
  if (!cfg) return tl::unexpected(from_dsp(cfg.error()));
  return std::move(*cfg);
}

pipeline_result<loaded_capture> load_capture(const fs::path& path, const dsp::radar_config& cfg,
                                             const layout_request& layout) {
  auto bytes = read_capture_files(path);
  if (!bytes) return io_error(bytes.error());
  loaded_capture out;
  out.cfg = cfg;
  out.files = bytes->files;
  dsp::capture_layout l = dsp::default_layout(cfg);
  if (layout.auto_detect) {
    auto det = dsp::detect_layout(bytes->bytes, cfg);
    if (!det) return tl::unexpected(from_dsp(det.error(), path.string()));
    l = det->best();
    out.detection = std::move(*det);
  }
  if (layout.lanes) l.lanes = *layout.lanes;
  if (layout.iq) l.iq = *layout.iq;
  if (layout.num_lanes) l.num_lanes = *layout.num_lanes;
  auto dec = dsp::decode_capture(bytes->bytes, cfg, l);
  if (!dec) return tl::unexpected(from_dsp(dec.error(), path.string()));
  out.decoded = std::move(*dec);
  return out;
}

dsp::sigma_pec_model physical_optics_pec_model(const dsp::radar_config& cfg) {
  return [channels = dsp::array_channels(cfg), lambda = cfg.derived.wavelength_m](
             const dsp::geometry_hint& g, double front_range_m, double angle_deg) {
    const dsp::body b = dsp::place_for_measurement(g, front_range_m, angle_deg);
    return dsp::effective_rcs_m2(b, dsp::material::pec(), lambda, channels);
  };
}

// Flat faces (plates, box fronts) are placed where the physical-optics model predicts their measured
// azimuth, and the σ_PEC spread over every such position is the placement uncertainty
// (docs/physics.md §7); curved bodies are insensitive to millimetres and keep the plain model.
dsp::sigma_pec_estimator physical_optics_pec_estimator(const dsp::radar_config& cfg) {
  return [cfg, plain = physical_optics_pec_model(cfg)](const dsp::geometry_hint& g, double front_range_m,
                                                       double angle_deg) {
    dsp::pec_estimate est;
    if (g.shape != dsp::shape_kind::plate && g.shape != dsp::shape_kind::box) {
      est.sigma_m2 = plain(g, front_range_m, angle_deg);
      return est;
    }
    const dsp::flat_face_pec f = dsp::flat_face_pec_from_azimuth(g, front_range_m, angle_deg, cfg);
    // The value stays on the azimuth ray (the documented placement): which of the azimuth-consistent
    // positions is the real one the peak azimuth cannot tell (several fit, 8–16 mm apart), so the
    // 1-σ interval reaches the σ_PEC of every one of them instead (docs/physics.md §7).
    est.sigma_m2 = f.naive_sigma_pec_m2;
    est.placement_rel = std::max({0.0, std::log(f.sigma_max_m2 / f.naive_sigma_pec_m2),
                                  std::log(f.naive_sigma_pec_m2 / f.sigma_min_m2)});
    if (est.placement_rel > 0.05 || f.candidates == 0) {
      std::ostringstream os;
      os.precision(3);
      if (f.candidates == 0) {
        os << "flat face: no lateral position within ±" << 1e3 * f.window_m
           << " mm reproduces the measured azimuth (turned or raised face?); σ_PEC is uncertain by "
           << 10.0 * std::log10(f.sigma_max_m2 / f.sigma_min_m2) << " dB and the Γ_f interval is widened";
      } else {
        os << "flat face in its near field: the measured azimuth fits " << f.candidates
           << " lateral positions within ±" << 1e3 * f.window_m << " mm whose σ_PEC spans "
           << 10.0 * std::log10(f.sigma_max_m2 / f.sigma_min_m2) << " dB (σ_PEC on the azimuth ray is "
           << 10.0 * std::log10(f.naive_sigma_pec_m2 / f.sigma_pec_m2)
           << " dB from the position nearest the array's phase-centre ray); the Γ_f interval is widened to cover them";
      }
      est.note = os.str();
    }
    return est;
  };
}

pipeline_result<dsp::calibration> load_calibration(const fs::path& path) {
  auto text = read_text_file(path);
  if (!text) return io_error(text.error());
  json j = json::parse(*text, nullptr, false);
  if (j.is_discarded()) return tl::unexpected(pipeline_error{"invalid_argument", path.string() + ": calibration is not valid JSON"});
  auto c = calibration_from_json(j, path.string());
  if (!c) return tl::unexpected(pipeline_error{"invalid_argument", c.error()});
  return std::move(*c);
}

pipeline_result<void> save_calibration(const dsp::calibration& cal, const fs::path& path) {
  const std::string text = calibration_to_json(cal).dump(2) + "\n";
  auto r = write_file_atomic(path, text.data(), text.size());
  if (!r) return io_error(r.error());
  return {};
}

pipeline_result<dsp::calibration> calibrate(const capture_request& req, double sphere_diameter_m) {
  if (!std::isfinite(sphere_diameter_m) || sphere_diameter_m <= 0.0) {
    std::ostringstream os;
    os << "--sphere-diameter-m must be a positive number of metres (got " << sphere_diameter_m << ")";
    return tl::unexpected(pipeline_error{"invalid_argument", os.str()});
  }
  auto cfg = load_config(req.cfg);
  if (!cfg) return tl::unexpected(cfg.error());
  auto m = measure_capture(req.capture, req, *cfg, std::nullopt);
  if (!m) return tl::unexpected(m.error());
  auto cal = dsp::make_calibration(to_stats(m->target, m->capture.decoded.report), sphere_diameter_m, *cfg,
                                   dsp::processing_id(req.processing.processing));
  if (!cal) return tl::unexpected(from_dsp(cal.error()));
  cal->source = req.capture.string();
  cal->created_utc = utc_now();
  return std::move(*cal);
}

pipeline_result<analysis> analyze(const analyze_request& req) {
  auto cfg = load_config(req.cfg);
  if (!cfg) return tl::unexpected(cfg.error());
  const std::string proc_id = dsp::processing_id(req.processing.processing);

  std::optional<dsp::calibration> cal;
  if (req.calibration) {
    auto c = load_calibration(*req.calibration);
    if (!c) return tl::unexpected(c.error());
    auto ok = dsp::check_calibration(*c, *cfg, proc_id);
    if (!ok) return tl::unexpected(from_dsp(ok.error(), req.calibration->string()));
    cal = std::move(*c);
  }

  auto m = measure_capture(req.capture, req, *cfg, std::nullopt);
  if (!m) return tl::unexpected(m.error());

  dsp::em_options em_opt;
  em_opt.geometry = req.geometry;
  em_opt.pec_model = physical_optics_pec_model(*cfg);
  em_opt.pec_estimator = physical_optics_pec_estimator(*cfg);
  if (req.reference) {
    auto ref = measure_capture(*req.reference, req, *cfg, m->background, true);
    if (!ref) return tl::unexpected(pipeline_error{ref.error().kind, "reference: " + ref.error().message});
    em_opt.reference = dsp::reference_measurement{to_stats(ref->target, ref->capture.decoded.report)};
  }
  auto em = dsp::estimate_em(to_stats(m->target, m->capture.decoded.report), cal ? &*cal : nullptr, *cfg, em_opt);
  if (!em) return tl::unexpected(from_dsp(em.error()));

  analysis a;
  a.em = std::move(*em);
  a.target = m->target;
  json capture = capture_json(m->capture, req.capture);
  capture["background"] = req.background ? json(req.background->string()) : json(nullptr);
  capture["calibration"] = req.calibration ? json(req.calibration->string()) : json(nullptr);
  capture["reference"] = req.reference ? json(req.reference->string()) : json(nullptr);
  capture["geometry"] = req.geometry ? geometry_to_json(*req.geometry) : json(nullptr);
  capture["processing"] = proc_id;
  capture["target"] = target_json(m->target);
  capture["prca_m2"] = a.em.prca_m2;
  capture["beamwidth_deg"] = a.em.beamwidth_deg;
  capture["sigma_pec_m2"] = a.em.sigma_pec_m2 ? json(*a.em.sigma_pec_m2) : json(nullptr);
  a.json = json{{"capture", capture},
                {"parameters", parameters_to_json(a.em)},
                {"uncertainty", uncertainty_to_json(a.em)},
                {"flags", flags_to_json(a.em)},
                {"notes", a.em.notes}};
  a.json["flags"]["background_subtracted"] = m->target.background_subtracted;

  if (req.maps_dir) {
    auto w = write_maps(*req.maps_dir, *m, *cfg, effective_options(req));
    if (!w) return tl::unexpected(w.error());
    a.json["capture"]["maps_dir"] = req.maps_dir->string();
  }
  return a;
}

std::string format_table(const analysis& a) {
  const auto& e = a.em;
  std::ostringstream os;
  auto iv = [&](const dsp::interval& v, int prec) {
    std::ostringstream s;
    s << std::setprecision(prec) << "[" << v.lo << ", ";
    if (v.hi) s << *v.hi;
    else s << "open";
    s << "]";
    return s.str();
  };
  auto row = [&](const char* name, const char* unit, const std::optional<double>& v, const std::optional<dsp::interval>& i, int prec) {
    os << "  " << std::left << std::setw(24) << name << std::setw(7) << unit;
    if (v) {
      std::ostringstream s;
      s << std::setprecision(prec) << *v;
      os << std::setw(12) << s.str() << (i ? iv(*i, prec) : "");
    } else {
      os << "—";
    }
    os << "\n";
  };
  const auto& cap = a.json["capture"];
  os << "capture " << cap["file"].get<std::string>() << ": " << cap["frames"].get<std::size_t>() << " frames, layout "
     << cap["layout"]["name"].get<std::string>() << ", normalization " << dsp::to_string(e.flags.normalization) << "\n";
  if (cap.contains("layout_detection")) os << "layout check: " << cap["layout_detection"]["verdict"].get<std::string>() << "\n";
  os << "  " << std::left << std::setw(24) << "parameter" << std::setw(7) << "unit" << std::setw(12) << "value"
     << "68 % interval\n";
  row("range", "m", e.range_m, e.range_iv, 4);
  row("velocity", "m/s", e.velocity_mps, e.velocity_iv, 3);
  row("angle", "deg", e.angle_deg, e.angle_iv, 3);
  row("snr", "dB", e.snr_db, e.snr_db_iv, 3);
  row("rcs", "m^2", e.rcs_m2, e.rcs_iv, 3);
  row("reflection_coefficient", "", e.reflection_coefficient, e.reflection_iv, 3);
  row("fresnel_coefficient", "", e.fresnel_coefficient, e.fresnel_iv, 3);
  row("relative_permittivity", "", e.relative_permittivity, e.permittivity_iv, 3);
  std::vector<std::string> set;
  for (auto& [k, v] : a.json["flags"].items()) {
    if (v.is_boolean() && v.get<bool>()) set.push_back(k);
  }
  os << "flags:";
  if (set.empty()) os << " none";
  for (const auto& s : set) os << " " << s;
  os << "\n";
  for (const auto& n : e.notes) os << "note: " << n << "\n";
  for (const auto& w : cap["warnings"]) os << "warning: " << w.get<std::string>() << "\n";
  return os.str();
}

}  // namespace llmaterial::server
