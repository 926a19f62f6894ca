#include "llmaterial/pipeline/contract_json.hpp"

#include <cmath>

#include "llmaterial/pipeline/files.hpp"
#include "llmaterial/pipeline/analyze.hpp"

namespace llmaterial::pipeline {

using nlohmann::json;

namespace {

tl::expected<double, std::string> number_field(const json& j, const char* obj, const char* key) {
  if (!j.contains(key)) return tl::unexpected(std::string(obj) + "." + key + " is missing");
  const auto& v = j.at(key);
  if (!v.is_number()) return tl::unexpected(std::string(obj) + "." + key + " must be a number (got " + v.dump() + ")");
  return v.get<double>();
}

json opt_number(const std::optional<double>& v) {
  if (!v || !std::isfinite(*v)) return nullptr;
  return *v;
}

json interval_json(const dsp::interval& iv) { return json::array({iv.lo, opt_number(iv.hi)}); }

json interval_json(const std::optional<dsp::interval>& iv) {
  if (!iv) return nullptr;
  return interval_json(*iv);
}

json layout_json(const dsp::capture_layout& l) {
  return json{{"lanes", l.lanes == dsp::lane_layout::raw ? "raw" : "delaned"},
              {"iq", l.iq == dsp::iq_order::i_first ? "i-first" : "q-first"},
              {"num_lanes", l.num_lanes},
              {"interleaved", l.interleaved},
              {"name", dsp::to_string(l)}};
}

json capture_json(const analysis& a) {
  const auto& r = a.capture.report;
  const auto& cfg = a.cfg;
  json files = json::array();
  for (const auto& f : a.capture.files) files.push_back(f);
  json j{{"file", a.capture.name},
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
          {{"source", cfg.source},
           {"fingerprint", cfg.fingerprint()},
           {"start_freq_hz", cfg.derived.start_freq_hz},
           {"slope_hz_per_s", cfg.derived.slope_hz_per_s},
           {"range_resolution_m", cfg.derived.range_resolution_m},
           {"wavelength_m", cfg.derived.wavelength_m},
           {"virtual_channels", cfg.derived.num_virtual},
           {"loops", cfg.derived.num_loops},
           {"samples", cfg.derived.num_samples},
           {"warnings", cfg.warnings}}}};
  if (a.capture.detection) {
    json hyps = json::array();
    for (const auto& h : a.capture.detection->hypotheses) {
      hyps.push_back({{"layout", dsp::to_string(h.layout)}, {"image_rejection_db", h.image_rejection_db}, {"score", h.score}});
    }
    j["layout_detection"] = {{"verdict", a.capture.detection->verdict},
                             {"margin_db", a.capture.detection->margin_db},
                             {"confident", a.capture.detection->confident},
                             {"hypotheses", hyps}};
  }
  return j;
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

tl::expected<dsp::geometry_hint, std::string> geometry_from_json(const json& j) {
  if (!j.is_object()) return tl::unexpected(std::string("geometry must be a JSON object like {\"shape\": \"cylinder\", \"radius_m\": 0.035, \"height_m\": 0.2}"));
  if (!j.contains("shape") || !j["shape"].is_string()) return tl::unexpected(std::string("geometry.shape is missing (sphere, cylinder, plate or box)"));
  const auto shape = dsp::shape_from_string(j["shape"].get<std::string>());
  if (!shape) return tl::unexpected("geometry.shape '" + j["shape"].get<std::string>() + "' is not one of sphere, cylinder, plate, box");
  dsp::geometry_hint g;
  g.shape = *shape;
  auto need = [&](const char* key, double& out) -> tl::expected<void, std::string> {
    auto v = number_field(j, "geometry", key);
    if (!v) return tl::unexpected(v.error());
    out = *v;
    return {};
  };
  tl::expected<void, std::string> r;
  switch (g.shape) {
    case dsp::shape_kind::sphere: r = need("radius_m", g.radius_m); break;
    case dsp::shape_kind::cylinder:
      r = need("radius_m", g.radius_m);
      if (r) r = need("height_m", g.height_m);
      break;
    case dsp::shape_kind::plate:
      r = need("width_m", g.width_m);
      if (r) r = need("height_m", g.height_m);
      break;
    case dsp::shape_kind::box:
      r = need("width_m", g.width_m);
      if (r) r = need("height_m", g.height_m);
      if (r) r = need("depth_m", g.depth_m);
      break;
  }
  if (!r) return tl::unexpected(r.error());
  for (const char* key : {"hollow", "solid"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_boolean()) return tl::unexpected("geometry." + std::string(key) + " must be true or false");
    const bool hollow = j[key].get<bool>() == (std::string_view(key) == "hollow");
    if (g.hollow && *g.hollow != hollow) return tl::unexpected(std::string("geometry.hollow and geometry.solid contradict each other"));
    g.hollow = hollow;
  }
  if (j.contains("wall_thickness_m")) {
    auto t = number_field(j, "geometry", "wall_thickness_m");
    if (!t) return tl::unexpected(t.error());
    g.wall_thickness_m = *t;
  }
  auto v = dsp::validate(g);
  if (!v) return tl::unexpected(v.error().message);
  return g;
}

json geometry_to_json(const dsp::geometry_hint& g) {
  json j{{"shape", dsp::to_string(g.shape)}};
  switch (g.shape) {
    case dsp::shape_kind::sphere: j["radius_m"] = g.radius_m; break;
    case dsp::shape_kind::cylinder: j["radius_m"] = g.radius_m; j["height_m"] = g.height_m; break;
    case dsp::shape_kind::plate: j["width_m"] = g.width_m; j["height_m"] = g.height_m; break;
    case dsp::shape_kind::box: j["width_m"] = g.width_m; j["height_m"] = g.height_m; j["depth_m"] = g.depth_m; break;
  }
  if (g.hollow) j["hollow"] = *g.hollow;
  if (g.wall_thickness_m) j["wall_thickness_m"] = *g.wall_thickness_m;
  return j;
}

tl::expected<dsp::geometry_hint, std::string> geometry_from_text_or_file(const std::string& text) {
  std::string body = text;
  std::string origin = "--geometry";
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return tl::unexpected(std::string("--geometry is empty"));
  if (text[first] != '{') {
    auto file = read_text_file(text);
    if (!file) return tl::unexpected("--geometry is neither inline JSON nor a readable file: " + file.error());
    body = *file;
    origin = text;
  }
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded()) return tl::unexpected(origin + ": not valid JSON");
  auto g = geometry_from_json(j);
  if (!g) return tl::unexpected(origin + ": " + g.error());
  return g;
}

json calibration_to_json(const dsp::calibration& c) {
  return json{{"kind", "llmaterial.calibration"},
              {"version", 1},
              {"k_m2", c.k_m2},
              {"k_rel_uncertainty", c.k_rel_uncertainty},
              {"sphere_diameter_m", c.sphere_diameter_m},
              {"sigma_cal_m2", c.sigma_cal_m2},
              {"sigma_cal_effective_m2", c.sigma_cal_effective_m2},
              {"range_m", c.range_m},
              {"angle_deg", c.angle_deg},
              {"snr_db", c.snr_db},
              {"frames", c.frames},
              {"fingerprint", c.fingerprint},
              {"fingerprint_text", c.fingerprint_text},
              {"processing", c.processing},
              {"source", c.source},
              {"created_utc", c.created_utc}};
}

tl::expected<dsp::calibration, std::string> calibration_from_json(const json& j, const std::string& source) {
  if (!j.is_object() || j.value("kind", "") != "llmaterial.calibration") {
    return tl::unexpected(source + ": not an LLMaterial calibration file (expected \"kind\": \"llmaterial.calibration\"; make one with llmaterial calibrate)");
  }
  dsp::calibration c;
  for (auto [key, dst] : {std::pair{"k_m2", &c.k_m2}, std::pair{"k_rel_uncertainty", &c.k_rel_uncertainty},
                          std::pair{"sphere_diameter_m", &c.sphere_diameter_m}, std::pair{"range_m", &c.range_m}}) {
    auto v = number_field(j, "calibration", key);
    if (!v) return tl::unexpected(source + ": " + v.error());
    *dst = *v;
  }
  // Physically possible values only (issue 11 #8). K = P·R⁴/σ in processed units: the largest
  // power the ADC can produce (full scale on every sample, channel and loop) at 100 m from a 1 mm
  // sphere stays below 1e30, so a larger K cannot come from a measurement.
  if (!(c.k_m2 > 0.0) || !std::isfinite(c.k_m2) || c.k_m2 > 1e30)
    return tl::unexpected(source + ": calibration.k_m2 must be a positive number no larger than 1e30 (got " + j["k_m2"].dump() + ")");
  if (!(c.k_rel_uncertainty >= 0.0 && c.k_rel_uncertainty < 1.0))
    return tl::unexpected(source + ": calibration.k_rel_uncertainty must be in [0, 1) (got " + j["k_rel_uncertainty"].dump() + ")");
  if (!(c.sphere_diameter_m > 0.0 && c.sphere_diameter_m <= 2.0))
    return tl::unexpected(source + ": calibration.sphere_diameter_m must be in (0, 2] metres (got " + j["sphere_diameter_m"].dump() + ")");
  if (!(c.range_m > 0.0 && c.range_m <= 100.0))
    return tl::unexpected(source + ": calibration.range_m must be in (0, 100] metres (got " + j["range_m"].dump() + ")");
  for (auto [key, dst] : {std::pair{"fingerprint", &c.fingerprint}, std::pair{"processing", &c.processing}}) {
    if (!j.contains(key) || !j[key].is_string()) return tl::unexpected(source + ": calibration." + key + " is missing");
    *dst = j[key].get<std::string>();
  }
  // Optional fields: absent is fine, the wrong type is a message naming the field (not an
  // internal JSON exception).
  for (auto [key, dst] : {std::pair{"sigma_cal_m2", &c.sigma_cal_m2}, std::pair{"sigma_cal_effective_m2", &c.sigma_cal_effective_m2},
                          std::pair{"angle_deg", &c.angle_deg}, std::pair{"snr_db", &c.snr_db}}) {
    if (!j.contains(key)) continue;
    auto v = number_field(j, "calibration", key);
    if (!v) return tl::unexpected(source + ": " + v.error());
    *dst = *v;
  }
  if (j.contains("frames")) {
    if (!j["frames"].is_number_integer() || j["frames"].get<long long>() < 0 || j["frames"].get<long long>() > 1'000'000'000)
      return tl::unexpected(source + ": calibration.frames must be a whole number of frames (got " + j["frames"].dump() + ")");
    c.frames = static_cast<int>(j["frames"].get<long long>());
  }
  for (auto [key, dst] : {std::pair{"fingerprint_text", &c.fingerprint_text}, std::pair{"source", &c.source},
                          std::pair{"created_utc", &c.created_utc}}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_string()) return tl::unexpected(source + ": calibration." + key + " must be a string (got " + j[key].dump() + ")");
    *dst = j[key].get<std::string>();
  }
  return c;
}

json parameters_to_json(const dsp::em_result& r) {
  return json{{"range_m", r.range_m},
              {"velocity_mps", r.velocity_mps},
              {"angle_deg", r.angle_deg},
              {"snr_db", r.snr_db},
              {"rcs_m2", opt_number(r.rcs_m2)},
              {"reflection_coefficient", opt_number(r.reflection_coefficient)},
              {"fresnel_coefficient", opt_number(r.fresnel_coefficient)},
              {"relative_permittivity", opt_number(r.relative_permittivity)}};
}

json uncertainty_to_json(const dsp::em_result& r) {
  return json{{"range_m", interval_json(r.range_iv)},
              {"velocity_mps", interval_json(r.velocity_iv)},
              {"angle_deg", interval_json(r.angle_iv)},
              {"snr_db", interval_json(r.snr_db_iv)},
              {"rcs_m2", interval_json(r.rcs_iv)},
              {"reflection_coefficient", interval_json(r.reflection_iv)},
              {"fresnel_coefficient", interval_json(r.fresnel_iv)},
              {"relative_permittivity", interval_json(r.permittivity_iv)},
              {"confidence_level", 0.68}};
}

json flags_to_json(const dsp::em_result& r) {
  const auto& f = r.flags;
  return json{{"normalization", dsp::to_string(f.normalization)},
              {"calibrated", f.calibrated},
              {"conductor_like", f.conductor_like},
              {"low_snr", f.low_snr},
              {"adc_clipping", f.adc_clipping},
              {"fov_edge", f.fov_edge},
              {"near_field", f.near_field},
              {"incidence_outside_model", f.incidence_outside_model},
              {"low_confidence", f.low_confidence},
              {"polarization", dsp::to_string(f.pol)},
              {"incidence_deg", f.incidence_deg}};
}

json flags_to_json(const analysis& a) {
  json f = flags_to_json(a.em);
  f["background_subtracted"] = a.target.background_subtracted;
  return f;
}

json analysis_to_json(const analysis& a) {
  json capture = capture_json(a);
  auto name_or_null = [](const std::string& s) { return s.empty() ? json(nullptr) : json(s); };
  capture["background"] = name_or_null(a.background_name);
  capture["calibration"] = name_or_null(a.calibration_name);
  capture["reference"] = name_or_null(a.reference_name);
  capture["geometry"] = a.geometry ? geometry_to_json(*a.geometry) : json(nullptr);
  capture["processing"] = a.processing_id;
  capture["target"] = target_json(a.target);
  capture["prca_m2"] = a.em.prca_m2;
  capture["beamwidth_deg"] = a.em.beamwidth_deg;
  capture["sigma_pec_m2"] = a.em.sigma_pec_m2 ? json(*a.em.sigma_pec_m2) : json(nullptr);
  return json{{"capture", capture},
              {"parameters", parameters_to_json(a.em)},
              {"uncertainty", uncertainty_to_json(a.em)},
              {"flags", flags_to_json(a)},
              {"notes", a.em.notes}};
}

json timings_to_json(const stage_timings& t) {
  return json{{"decode", t.decode_ms}, {"dsp", t.dsp_ms}, {"em", t.em_ms}, {"maps", t.maps_ms}};
}

json map_to_json(const map2d& m, int max_rows, int max_cols) {
  // Max-pool to at most max_rows × max_cols so a dashboard gets the peaks, not an average that hides them.
  const int rs = std::max(1, (m.rows + max_rows - 1) / std::max(1, max_rows));
  const int cs = std::max(1, (m.cols + max_cols - 1) / std::max(1, max_cols));
  const int rows = (m.rows + rs - 1) / rs, cols = (m.cols + cs - 1) / cs;
  json values = json::array();
  std::vector<double> row_axis, col_axis;
  for (int r = 0; r < rows; ++r) {
    json row = json::array();
    for (int c = 0; c < cols; ++c) {
      float v = 0;
      for (int i = r * rs; i < std::min(m.rows, (r + 1) * rs); ++i)
        for (int k = c * cs; k < std::min(m.cols, (c + 1) * cs); ++k)
          v = std::max(v, m.values[static_cast<std::size_t>(i) * m.cols + k]);
      row.push_back(10.0 * std::log10(std::max(1e-30, static_cast<double>(v))));
    }
    values.push_back(std::move(row));
  }
  for (int r = 0; r < rows; ++r) row_axis.push_back(m.row_axis.empty() ? r : m.row_axis[std::min<std::size_t>(r * rs, m.row_axis.size() - 1)]);
  for (int c = 0; c < cols; ++c) col_axis.push_back(m.col_axis.empty() ? c : m.col_axis[std::min<std::size_t>(c * cs, m.col_axis.size() - 1)]);
  return json{{"shape", {rows, cols}}, {"unit", "dB"}, {"rows", {{"label", m.row_label}, {"values", row_axis}}},
              {"cols", {{"label", m.col_label}, {"values", col_axis}}}, {"values", std::move(values)}};
}

}  // namespace llmaterial::pipeline
