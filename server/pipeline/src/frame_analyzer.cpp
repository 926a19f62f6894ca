#include "llmaterial/pipeline/frame_analyzer.hpp"

#include <utility>

#include "measure_stream.hpp"

namespace llmaterial::pipeline {

namespace detail {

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

result<measured_stream> measure_source(dsp::frame_processor& processor, capture_source& source,
                                       const measure_options& req, const dsp::target_hint* hint,
                                       const std::string& name) {
  auto tm = dsp::measure_target(processor, *source.frames, source.report.layout, req.window, req.processing.measure, hint);
  if (!tm) return tl::unexpected(from_dsp(tm.error(), name));
  // Plausibility gate (issue 11): a stream of zeros is a card that recorded nothing, not a
  // measurement — with a background subtracted it would show the background's clutter, negated,
  // as a strong "target". Refused, never identified.
  if (tm->peak_adc_amplitude == 0.0f) {
    return fail(error_kind::invalid_capture,
                "every sample of its " + std::to_string(source.frames->frames()) +
                    " frames is 0: the capture card recorded no radar data (is the LVDS cable seated, was the radar started?); nothing to measure",
                name);
  }
  measured_stream m;
  m.report = source.report;
  m.report.clipped_samples = tm->clipped_components;
  // Two components (I, Q) per complex sample, four bytes per sample: as decode_capture counts them.
  m.report.total_components = source.frames->frames() * (source.frames->bytes_per_frame() / 2);
  m.target = std::move(*tm);
  return m;
}

result<dsp::frame_processor> make_processor(const dsp::radar_config& cfg, const measure_options& req,
                                            const capture_data* background,
                                            std::optional<dsp::background_model>& model, stage_timings& t) {
  const auto t0 = std::chrono::steady_clock::now();
  if (background) {
    auto src = open_capture(*background, cfg, req.layout);
    if (!src) return tl::unexpected(error{src.error().kind, "background: " + src.error().message, src.error().where});
    auto m = dsp::build_background_model(*src->frames, cfg, src->report.layout, req.processing.processing.range_window);
    if (!m) return tl::unexpected(from_dsp(m.error(), "background " + background->name));
    model = std::move(*m);
  }
  auto proc = dsp::frame_processor::create(cfg, req.processing.processing, model ? &*model : nullptr);
  if (!proc) return tl::unexpected(from_dsp(proc.error()));
  t.decode_ms += ms_since(t0);
  return std::move(*proc);
}

}  // namespace detail

namespace {

map2d to_map(const dsp::power_map& p, std::span<const double> rows, std::span<const double> cols, std::string rl,
             std::string cl) {
  map2d out;
  out.rows = p.rows;
  out.cols = p.cols;
  out.values = p.values;
  out.row_axis.assign(rows.begin(), rows.end());
  out.col_axis.assign(cols.begin(), cols.end());
  out.row_label = std::move(rl);
  out.col_label = std::move(cl);
  return out;
}

}  // namespace

struct frame_analyzer::state {
  dsp::radar_config cfg;
  measure_options measure;
  std::optional<dsp::calibration> calibration;
  std::string calibration_name;  // as the analysis reports it
  std::optional<dsp::geometry_hint> geometry;
  bool maps = false;
  std::string background_name, reference_name;
  std::string processing_id;
  dsp::capture_layout layout;
  dsp::frame_processor processor;
  dsp::em_options em;
  stage_timings setup;

  state(dsp::frame_processor p) : processor(std::move(p)) {}

  result<analysis> run(dsp::frame_source& frames, capture_source& source, const std::string& name,
                       const std::vector<std::string>& files);
};

frame_analyzer::frame_analyzer(std::unique_ptr<state> s) : s_(std::move(s)) {}
frame_analyzer::frame_analyzer(frame_analyzer&&) noexcept = default;
frame_analyzer& frame_analyzer::operator=(frame_analyzer&&) noexcept = default;
frame_analyzer::~frame_analyzer() = default;

result<frame_analyzer> frame_analyzer::create(const dsp::radar_config& cfg, const analyze_options& req) {
  if (req.calibration) {
    auto ok = check_calibration(*req.calibration, cfg, req.measure,
                                req.calibration_name.empty() ? std::string("calibration") : req.calibration_name);
    if (!ok) return tl::unexpected(ok.error());
  }
  stage_timings setup;
  std::optional<dsp::background_model> model;
  auto proc = detail::make_processor(cfg, req.measure, req.background, model, setup);
  if (!proc) return tl::unexpected(proc.error());
  auto s = std::make_unique<state>(std::move(*proc));
  s->cfg = cfg;
  s->measure = req.measure;
  s->calibration = req.calibration;
  if (req.calibration) s->calibration_name = req.calibration_name.empty() ? req.calibration->source : req.calibration_name;
  s->geometry = req.geometry;
  s->maps = req.maps;
  if (req.background) s->background_name = req.background->name;
  s->processing_id = dsp::processing_id(req.measure.processing.processing);
  s->layout = resolve_layout(cfg, req.measure.layout);
  s->em.geometry = req.geometry;
  s->em.pec_model = physical_optics_pec_model(cfg);
  s->em.pec_estimator = physical_optics_pec_estimator(cfg);
  if (req.reference) {
    // The reference (a metal body of the same shape) is measured once, with the scene's
    // background and processing but never the scene's hint.
    const auto t0 = std::chrono::steady_clock::now();
    auto src = open_capture(*req.reference, cfg, req.measure.layout);
    if (!src) return tl::unexpected(error{src.error().kind, "reference: " + src.error().message, src.error().where});
    s->setup.decode_ms += detail::ms_since(t0);
    const auto t1 = std::chrono::steady_clock::now();
    auto ref = detail::measure_source(s->processor, *src, req.measure, nullptr, req.reference->name);
    if (!ref) return tl::unexpected(error{ref.error().kind, "reference: " + ref.error().message, ref.error().where});
    s->em.reference = dsp::reference_measurement{detail::to_stats(ref->target, ref->report)};
    s->reference_name = req.reference->name;
    s->setup.dsp_ms += detail::ms_since(t1);
  }
  s->setup.decode_ms += setup.decode_ms;
  return frame_analyzer(std::move(s));
}

result<analysis> frame_analyzer::state::run(dsp::frame_source& frames, capture_source& source, const std::string& name,
                                            const std::vector<std::string>& files) {
  analysis a;
  a.cfg = cfg;
  a.processing_id = processing_id;
  auto t0 = std::chrono::steady_clock::now();
  const dsp::target_hint* hint = measure.hint ? &*measure.hint : nullptr;
  auto m = detail::measure_source(processor, source, measure, hint, name);
  if (!m) return tl::unexpected(m.error());
  a.timings.dsp_ms = detail::ms_since(t0);

  t0 = std::chrono::steady_clock::now();
  auto em_result = dsp::estimate_em(detail::to_stats(m->target, m->report), calibration ? &*calibration : nullptr, cfg, em);
  if (!em_result) return tl::unexpected(from_dsp(em_result.error(), name));
  a.timings.em_ms = detail::ms_since(t0);

  a.em = std::move(*em_result);
  a.capture.name = name;
  a.capture.files = files;
  a.capture.report = std::move(m->report);
  a.capture.detection = source.detection;
  a.background_name = background_name;
  a.reference_name = reference_name;
  a.calibration_name = calibration_name;
  a.geometry = geometry;
  a.target = std::move(m->target);
  if (maps) {
    // The maps show the last frame at the target's Doppler bin (processed again: pass 2 may
    // have left another frame in the processor).
    t0 = std::chrono::steady_clock::now();
    const std::size_t last = frames.frames() - 1;
    auto bytes = frames.frame(last);
    if (!bytes) return tl::unexpected(from_dsp(bytes.error(), name));
    auto r = processor.process_capture(*bytes, source.report.layout);
    if (!r) return tl::unexpected(from_dsp(r.error(), name));
    processor.compute_ra_map(a.target.cell.doppler_bin);
    analysis_maps out;
    out.rd = to_map(processor.rd_map(), processor.range_axis_m(), processor.velocity_axis_mps(), "range_m", "velocity_mps");
    out.ra = to_map(processor.ra_map(), processor.range_axis_m(), processor.angle_axis_deg(), "range_m", "angle_deg");
    out.frame = static_cast<int>(last);
    a.maps = std::move(out);
    a.timings.maps_ms = detail::ms_since(t0);
  }
  return a;
}

result<analysis> frame_analyzer::analyze(std::span<const std::span<const std::byte>> frames, const std::string& name) {
  if (frames.empty()) return fail(error_kind::invalid_argument, "no frames to analyse", name);
  const std::size_t bpf = s_->cfg.derived.bytes_per_frame;
  capture_source source;
  source.frames = std::make_unique<dsp::frame_list_source>(frames, bpf);
  auto n = dsp::describe_stream(frames.size() * bpf, s_->cfg, s_->layout, source.report);
  if (!n) return tl::unexpected(from_dsp(n.error(), name));
  return s_->run(*source.frames, source, name, {});
}

result<analysis> frame_analyzer::analyze(capture_source& source, const capture_data& capture) {
  return s_->run(*source.frames, source, capture.name, capture.files);
}

result<void> frame_analyzer::set_background(dsp::background_model model) {
  auto r = s_->processor.set_background(model);
  if (!r) return tl::unexpected(from_dsp(r.error()));
  return {};
}

void frame_analyzer::set_maps(bool maps) { s_->maps = maps; }

const dsp::capture_layout& frame_analyzer::layout() const { return s_->layout; }
const stage_timings& frame_analyzer::setup_timings() const { return s_->setup; }

result<dsp::background_model> build_background(const dsp::radar_config& cfg, std::span<const std::span<const std::byte>> frames,
                                               const measure_options& options) {
  dsp::frame_list_source source(frames, cfg.derived.bytes_per_frame);
  auto m = dsp::build_background_model(source, cfg, resolve_layout(cfg, options.layout),
                                       options.processing.processing.range_window);
  if (!m) return tl::unexpected(from_dsp(m.error(), "background"));
  return std::move(*m);
}

}  // namespace llmaterial::pipeline
