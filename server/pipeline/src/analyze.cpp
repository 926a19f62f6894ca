#include "llmaterial/pipeline/analyze.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <sstream>

#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/physical_optics.hpp"
#include "llmaterial/pipeline/contract_json.hpp"

namespace llmaterial::pipeline {


namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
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

dsp::target_options effective_options(const measure_options& req) {
  dsp::target_options o = req.processing;
  o.window = req.window;
  return o;
}

struct measured {
  dsp::decoded_capture capture;
  std::optional<dsp::layout_detection> detection;
  dsp::target_measurement target;
  std::optional<dsp::background_model> background;
};

// decode → background model → target over all frames: shared by analyze, calibrate and the
// reference capture, so all three see identical processing.
result<measured> measure_capture(const capture_data& capture, const measure_options& req, const dsp::radar_config& cfg,
                                 const capture_data* background, const std::optional<dsp::background_model>& bg_in,
                                 stage_timings& t, bool is_reference = false) {
  auto t0 = std::chrono::steady_clock::now();
  measured m;
  auto cap = decode(capture, cfg, req.layout, &m.detection);
  if (!cap) return tl::unexpected(cap.error());
  m.capture = std::move(*cap);
  m.background = bg_in;
  const auto opts = effective_options(req);
  if (!m.background && background) {
    auto bg = decode(*background, cfg, req.layout);
    if (!bg) return tl::unexpected(error{bg.error().kind, "background: " + bg.error().message, bg.error().where});
    auto model = dsp::build_background_model(bg->cube, cfg, opts.processing.range_window);
    if (!model) return tl::unexpected(from_dsp(model.error(), "background " + background->name));
    m.background = std::move(*model);
  }
  t.decode_ms += ms_since(t0);
  t0 = std::chrono::steady_clock::now();
  const dsp::target_hint* hint = (req.hint && !is_reference) ? &*req.hint : nullptr;
  auto tm = dsp::measure_target(m.capture.cube, cfg, opts, m.background ? &*m.background : nullptr, hint);
  if (!tm) return tl::unexpected(from_dsp(tm.error(), capture.name));
  m.target = std::move(*tm);
  t.dsp_ms += ms_since(t0);
  return m;
}

result<analysis_maps> compute_maps(const measured& m, const dsp::radar_config& cfg, const dsp::target_options& opts) {
  auto proc = dsp::frame_processor::create(cfg, opts.processing);
  if (!proc) return tl::unexpected(from_dsp(proc.error()));
  if (m.background) {
    auto r = proc->set_background(*m.background);
    if (!r) return tl::unexpected(from_dsp(r.error()));
  }
  const auto& cube = m.capture.cube;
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
  analysis_maps maps;
  maps.rd = to_map(proc->rd_map(), proc->range_axis_m(), proc->velocity_axis_mps(), "range_m", "velocity_mps");
  maps.ra = to_map(proc->ra_map(), proc->range_axis_m(), proc->angle_axis_deg(), "range_m", "angle_deg");
  maps.frame = static_cast<int>(cube.frames) - 1;
  return maps;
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

result<dsp::radar_config> parse_config(std::string_view text, const std::string& source) {
  auto cfg = dsp::parse_radar_config(text, source);
  if (!cfg) return tl::unexpected(from_dsp(cfg.error()));
  return std::move(*cfg);
}

result<dsp::decoded_capture> decode(const capture_data& capture, const dsp::radar_config& cfg,
                                    const layout_request& layout, std::optional<dsp::layout_detection>* detection) {
  if (capture.bytes.empty()) return fail(error_kind::invalid_capture, "the capture is empty (0 bytes)", capture.name);
  dsp::capture_layout l = dsp::default_layout(cfg);
  if (layout.auto_detect) {
    auto det = dsp::detect_layout(capture.bytes, cfg);
    if (!det) return tl::unexpected(from_dsp(det.error(), capture.name));
    l = det->best();
    if (detection) *detection = std::move(*det);
  }
  if (layout.lanes) l.lanes = *layout.lanes;
  if (layout.iq) l.iq = *layout.iq;
  if (layout.num_lanes) l.num_lanes = *layout.num_lanes;
  auto dec = dsp::decode_capture(capture.bytes, cfg, l);
  if (!dec) return tl::unexpected(from_dsp(dec.error(), capture.name));
  return std::move(*dec);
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

std::string utc_now() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::ostringstream os;
  os << std::put_time(&tm, "%Y-%m-%dT%H:%M:%SZ");
  return os.str();
}

result<void> check_calibration(const dsp::calibration& cal, const dsp::radar_config& cfg, const measure_options& options,
                               const std::string& where) {
  auto ok = dsp::check_calibration(cal, cfg, dsp::processing_id(options.processing.processing));
  if (!ok) return tl::unexpected(from_dsp(ok.error(), where));
  return {};
}

result<dsp::calibration> calibrate(const dsp::radar_config& cfg, const capture_data& sphere, const capture_data* background,
                                   const measure_options& options, double sphere_diameter_m) {
  if (!std::isfinite(sphere_diameter_m) || sphere_diameter_m <= 0.0) {
    std::ostringstream os;
    os << "the sphere diameter must be a positive number of metres (got " << sphere_diameter_m << ")";
    return fail(error_kind::invalid_argument, os.str(), "sphere_diameter_m");
  }
  stage_timings t;
  auto m = measure_capture(sphere, options, cfg, background, std::nullopt, t);
  if (!m) return tl::unexpected(m.error());
  auto cal = dsp::make_calibration(to_stats(m->target, m->capture.report), sphere_diameter_m, cfg,
                                   dsp::processing_id(options.processing.processing));
  if (!cal) return tl::unexpected(from_dsp(cal.error(), sphere.name));
  cal->source = sphere.name;
  cal->created_utc = utc_now();
  return std::move(*cal);
}

result<analysis> analyze(const dsp::radar_config& cfg, const capture_data& capture, const analyze_options& req) {
  analysis a;
  a.cfg = cfg;
  a.processing_id = dsp::processing_id(req.measure.processing.processing);
  if (req.calibration) {
    auto ok = check_calibration(*req.calibration, cfg, req.measure,
                                req.calibration_name.empty() ? std::string("calibration") : req.calibration_name);
    if (!ok) return tl::unexpected(ok.error());
  }
  auto m = measure_capture(capture, req.measure, cfg, req.background, std::nullopt, a.timings);
  if (!m) return tl::unexpected(m.error());

  auto t0 = std::chrono::steady_clock::now();
  dsp::em_options em_opt;
  em_opt.geometry = req.geometry;
  em_opt.pec_model = physical_optics_pec_model(cfg);
  em_opt.pec_estimator = physical_optics_pec_estimator(cfg);
  if (req.reference) {
    auto ref = measure_capture(*req.reference, req.measure, cfg, nullptr, m->background, a.timings, true);
    if (!ref) return tl::unexpected(error{ref.error().kind, "reference: " + ref.error().message, ref.error().where});
    em_opt.reference = dsp::reference_measurement{to_stats(ref->target, ref->capture.report)};
  }
  t0 = std::chrono::steady_clock::now();
  auto em = dsp::estimate_em(to_stats(m->target, m->capture.report), req.calibration ? &*req.calibration : nullptr, cfg, em_opt);
  if (!em) return tl::unexpected(from_dsp(em.error(), capture.name));
  a.timings.em_ms = ms_since(t0);

  a.em = std::move(*em);
  a.target = m->target;
  a.capture.name = capture.name;
  a.capture.files = capture.files;
  a.capture.report = m->capture.report;
  a.capture.detection = std::move(m->detection);
  if (req.background) a.background_name = req.background->name;
  if (req.reference) a.reference_name = req.reference->name;
  if (req.calibration) a.calibration_name = req.calibration_name.empty() ? req.calibration->source : req.calibration_name;
  a.geometry = req.geometry;
  if (req.maps) {
    t0 = std::chrono::steady_clock::now();
    auto maps = compute_maps(*m, cfg, effective_options(req.measure));
    if (!maps) return tl::unexpected(maps.error());
    a.maps = std::move(*maps);
    a.timings.maps_ms = ms_since(t0);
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
  os << "capture " << a.capture.name << ": " << a.capture.report.frames << " frames, layout "
     << dsp::to_string(a.capture.report.layout) << ", normalization " << dsp::to_string(e.flags.normalization) << "\n";
  if (a.capture.detection) os << "layout check: " << a.capture.detection->verdict << "\n";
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
  const auto flags = flags_to_json(a);  // a named object: items() of a temporary would dangle
  for (auto& [k, v] : flags.items()) {
    if (v.is_boolean() && v.get<bool>()) set.push_back(k);
  }
  os << "flags:";
  if (set.empty()) os << " none";
  for (const auto& s : set) os << " " << s;
  os << "\n";
  for (const auto& n : e.notes) os << "note: " << n << "\n";
  for (const auto& w : a.capture.report.warnings) os << "warning: " << w << "\n";
  return os.str();
}

}  // namespace llmaterial::pipeline
