#include "llmaterial/pipeline/analyze.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <sstream>

#include "llmaterial/dsp/frame_processor.hpp"
#include "llmaterial/dsp/physical_optics.hpp"
#include "llmaterial/pipeline/capture_source.hpp"
#include "llmaterial/pipeline/contract_json.hpp"
#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/frame_analyzer.hpp"
#include "measure_stream.hpp"

namespace llmaterial::pipeline {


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
  std::vector<std::byte> from_files;
  if (capture.from_files) {
    auto b = capture_stream_bytes(capture);
    if (!b) return tl::unexpected(b.error());
    from_files = std::move(*b);
  }
  const std::span<const std::byte> bytes = capture.from_files ? std::span<const std::byte>(from_files) : capture.bytes;
  if (bytes.empty()) return fail(error_kind::invalid_capture, "the capture is empty (0 bytes)", capture.name);
  dsp::capture_layout l = resolve_layout(cfg, layout);
  if (layout.auto_detect) {
    auto det = dsp::detect_layout(bytes, cfg);
    if (!det) return tl::unexpected(from_dsp(det.error(), capture.name));
    l = det->best();
    if (layout.lanes) l.lanes = *layout.lanes;
    if (layout.iq) l.iq = *layout.iq;
    if (layout.num_lanes) l.num_lanes = *layout.num_lanes;
    if (detection) *detection = std::move(*det);
  }
  auto dec = dsp::decode_capture(bytes, cfg, l);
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
  // The sphere's frames are streamed through the same processor and steps as analyze's.
  stage_timings t;
  std::optional<dsp::background_model> model;
  auto proc = detail::make_processor(cfg, options, background, model, t);
  if (!proc) return tl::unexpected(proc.error());
  auto src = open_capture(sphere, cfg, options.layout);
  if (!src) return tl::unexpected(src.error());
  auto m = detail::measure_source(*proc, *src, options, options.hint ? &*options.hint : nullptr, sphere.name);
  if (!m) return tl::unexpected(m.error());
  auto cal = dsp::make_calibration(detail::to_stats(m->target, m->report), sphere_diameter_m, cfg,
                                   dsp::processing_id(options.processing.processing));
  if (!cal) return tl::unexpected(from_dsp(cal.error(), sphere.name));
  cal->source = sphere.name;
  cal->created_utc = utc_now();
  return std::move(*cal);
}

result<analysis> analyze(const dsp::radar_config& cfg, const capture_data& capture, const analyze_options& req) {
  auto analyzer = frame_analyzer::create(cfg, req);
  if (!analyzer) return tl::unexpected(analyzer.error());
  const auto t1 = std::chrono::steady_clock::now();
  auto src = open_capture(capture, cfg, req.measure.layout);
  if (!src) return tl::unexpected(src.error());
  const double open_ms = detail::ms_since(t1);
  auto a = analyzer->analyze(*src, capture);
  if (!a) return tl::unexpected(a.error());
  // create() planned FFTW and built the background model and reference once; for one capture
  // that is part of its cost.
  const auto& setup = analyzer->setup_timings();
  a->timings.decode_ms += open_ms + setup.decode_ms;
  a->timings.dsp_ms += setup.dsp_ms;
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
