#include "llmaterial/dsp/target.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace llmaterial::dsp {

namespace {

struct mean_std {
  double mean = 0, std = 0;
};

template <class F>
mean_std stats_of(const std::vector<frame_measurement>& v, F&& get) {
  mean_std r;
  if (v.empty()) return r;
  for (const auto& m : v) r.mean += get(m);
  r.mean /= static_cast<double>(v.size());
  if (v.size() > 1) {
    double ss = 0;
    for (const auto& m : v) ss += (get(m) - r.mean) * (get(m) - r.mean);
    r.std = std::sqrt(ss / static_cast<double>(v.size() - 1));
  }
  return r;
}

struct pick {
  target_cell cell;
  float power = 0;
  int frame = 0;
  frame_measurement measured;  ///< the frame measured at its own pick (reused when the vote agrees)
};

}  // namespace

namespace {

// The two passes over `frames` frames; `process(f)` runs the processor on frame f (from a cube or
// from a frame source), so both overloads share every step and give the same numbers.
template <class Process>
result<target_measurement> measure_frames(frame_processor& fp_ref, int frames, Process&& process,
                                          const target_window& window, const measure_options& measure,
                                          const target_hint* hint) {
  frame_processor* fp = &fp_ref;
  // Pass 1: a target per frame, then the cell most frames agree on (±1 bin, so a target between
  // two range bins that alternates between them still counts as one).
  // Each frame is also measured at its own pick while it is processed: in the usual case every
  // frame agrees with the vote and pass 2 below has nothing left to process.
  std::vector<pick> picks;
  std::optional<error> first_error;
  float peak_adc = 0;
  for (int f = 0; f < frames; ++f) {
    if (auto r = process(f); !r) return tl::unexpected(r.error());
    peak_adc = std::max(peak_adc, fp->peak_adc_amplitude());
    auto c = fp->select_target(window, hint);
    if (c) {
      picks.push_back({*c, fp->rd_map()(c->range_bin, c->doppler_bin), f, fp->measure(*c, measure)});
    } else if (!first_error) {
      first_error = c.error();
    }
  }
  // The detections reported are the last frame's (the processor's state now).
  std::vector<detection> last_detections(fp->detections().begin(), fp->detections().end());
  if (picks.empty()) {
    error e = first_error.value_or(error{error_kind::no_target, "no target"});
    e.message += " [none of the " + std::to_string(frames) + " frames had one; first frame shown]";
    return tl::unexpected(e);
  }
  const int l = fp->num_loops();
  const auto near = [l](const target_cell& a, const target_cell& b) {
    int dd = std::abs(a.doppler_bin - b.doppler_bin);
    dd = std::min(dd, l - dd);
    return std::abs(a.range_bin - b.range_bin) <= 1 && dd <= 1;
  };
  std::size_t best = 0;
  int best_votes = -1;
  double best_power = -1;
  for (std::size_t i = 0; i < picks.size(); ++i) {
    int votes = 0;
    double power = 0;
    for (const auto& q : picks) {
      if (near(picks[i].cell, q.cell)) {
        ++votes;
        power += q.power;
      }
    }
    if (votes > best_votes || (votes == best_votes && power > best_power)) {
      best = i;
      best_votes = votes;
      best_power = power;
    }
  }
  const target_cell cell = picks[best].cell;

  // Pass 2: every frame measured at that cell — reprocessing only the frames whose own pick was
  // another cell (or none).
  target_measurement t;
  t.cell = cell;
  t.per_frame.reserve(static_cast<std::size_t>(frames));
  std::size_t next_pick = 0;
  for (int f = 0; f < frames; ++f) {
    while (next_pick < picks.size() && picks[next_pick].frame < f) ++next_pick;
    const bool reuse = next_pick < picks.size() && picks[next_pick].frame == f &&
                       picks[next_pick].cell.range_bin == cell.range_bin &&
                       picks[next_pick].cell.doppler_bin == cell.doppler_bin;
    if (reuse) {
      t.per_frame.push_back(picks[next_pick].measured);
      continue;
    }
    if (auto r = process(f); !r) return tl::unexpected(r.error());
    t.per_frame.push_back(fp->measure(cell, measure));
  }
  const auto& pf = t.per_frame;
  const auto rs = stats_of(pf, [](const frame_measurement& m) { return m.range_m; });
  const auto vs = stats_of(pf, [](const frame_measurement& m) { return m.velocity_mps; });
  const auto as = stats_of(pf, [](const frame_measurement& m) { return m.angle_deg; });
  const auto cs = stats_of(pf, [](const frame_measurement& m) { return m.angle_capon_deg; });
  const auto bs = stats_of(pf, [](const frame_measurement& m) { return m.angle_bartlett_deg; });
  const auto sl = stats_of(pf, [](const frame_measurement& m) { return m.snr_linear; });
  const auto sd = stats_of(pf, [](const frame_measurement& m) { return m.snr_db; });
  const auto pp = stats_of(pf, [](const frame_measurement& m) { return m.peak_power; });
  const auto np = stats_of(pf, [](const frame_measurement& m) { return m.noise_power; });
  t.range_m = rs.mean;
  t.range_std_m = rs.std;
  t.velocity_mps = vs.mean;
  t.velocity_std_mps = vs.std;
  t.is_static = std::all_of(pf.begin(), pf.end(), [](const frame_measurement& m) { return m.is_static; });
  t.angle_deg = as.mean;
  t.angle_std_deg = as.std;
  t.angle_capon_deg = cs.mean;
  t.angle_bartlett_deg = bs.mean;
  t.angle_method = measure.angle_method;
  t.angle_valid = std::all_of(pf.begin(), pf.end(), [](const frame_measurement& m) { return m.angle_valid; });
  t.snr_linear = sl.mean;
  t.snr_std_linear = sl.std;
  t.snr_db = 10 * std::log10(sl.mean);
  t.snr_std_db = sd.std;
  t.peak_power = pp.mean;
  t.noise_power = np.mean;
  t.noise_cells = pf.front().noise_cells;
  for (const auto& m : pf) {
    t.noise_cells = std::min(t.noise_cells, m.noise_cells);
    t.noise_fallback = t.noise_fallback || m.noise_fallback;
  }
  t.frames = frames;
  t.num_samples = fp->num_samples();
  t.num_loops = fp->num_loops();
  t.num_channels = fp->num_channels();
  t.integrated_samples = t.num_samples * t.num_loops;
  t.azimuth_elements = fp->azimuth().size();
  t.range_gains = fp->range_window_gains();
  t.doppler_gains = fp->doppler_window_gains();
  t.peak_adc_amplitude = peak_adc;
  const double margin = measure.edge_margin_deg;
  if (t.angle_valid) {
    t.at_window_edge = t.angle_deg - window.min_angle_deg < margin || window.max_angle_deg - t.angle_deg < margin;
    t.at_fov_edge = std::fabs(t.angle_deg) > measure.fov_deg - margin;
  }
  t.hint_used = hint != nullptr;
  t.background_subtracted = fp->has_background();
  t.detections = std::move(last_detections);
  return t;
}

}  // namespace

result<target_measurement> measure_target(const radar_cube& scene, const radar_config& cfg, const target_options& opt,
                                          const background_model* background, const target_hint* hint) {
  const auto& d = cfg.derived;
  if (scene.channels != d.num_virtual || scene.samples != d.num_samples || scene.loops != d.num_loops) {
    return fail(error_kind::mismatch, "capture has " + std::to_string(scene.loops) + " loops x " +
                                          std::to_string(scene.channels) + " channels x " + std::to_string(scene.samples) +
                                          " samples per frame, the config (" + cfg.source + ") " +
                                          std::to_string(d.num_loops) + " x " + std::to_string(d.num_virtual) + " x " +
                                          std::to_string(d.num_samples));
  }
  if (scene.frames <= 0) return fail(error_kind::invalid_argument, "capture has no complete frame");
  auto fp = frame_processor::create(cfg, opt.processing, background);
  if (!fp) return tl::unexpected(fp.error());
  return measure_frames(
      *fp, scene.frames, [&](int f) { return fp->process(scene.frame(f)); }, opt.window, opt.measure, hint);
}

result<target_measurement> measure_target(frame_processor& processor, frame_source& frames, const capture_layout& layout,
                                          const target_window& window, const measure_options& measure,
                                          const target_hint* hint) {
  if (frames.frames() == 0) return fail(error_kind::invalid_argument, "capture has no complete frame");
  if (frames.frames() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    return fail(error_kind::invalid_argument, "capture has more than 2^31 frames");
  }
  std::size_t clipped = 0;
  std::size_t clipped_until = 0;  // frames whose clipped components are counted (pass 1 reads each once)
  auto t = measure_frames(
      processor, static_cast<int>(frames.frames()),
      [&](int f) -> result<void> {
        auto bytes = frames.frame(static_cast<std::size_t>(f));
        if (!bytes) return tl::unexpected(bytes.error());
        auto c = processor.process_capture(*bytes, layout);
        if (!c) return tl::unexpected(c.error());
        if (static_cast<std::size_t>(f) == clipped_until) {
          clipped += *c;
          ++clipped_until;
        }
        return {};
      },
      window, measure, hint);
  if (t) t->clipped_components = clipped;
  return t;
}

}  // namespace llmaterial::dsp
