// frame_processor: create() (checks, the array geometry, windows, buffers and FFTW plans, all
// made once), the background model, and the accessors. The per-frame stages are in
// frame_processor_{run,detect,measure,angle}.cpp (frame_processor_impl.hpp lists them).
#include "frame_processor_impl.hpp"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <mutex>
#include <string>

namespace llmaterial::dsp {

using detail::fc;
using detail::fft_buffer;
using detail::pi;
using detail::two_pi;

namespace {

// Median of Gamma(K, 1): the noise fallback converts a median of Gamma(K)-distributed cells to
// their mean (K = 1 gives the familiar median/ln 2).
double gamma_median(int k) {
  auto cdf = [k](double x) {
    double term = 1.0, sum = 1.0;
    for (int i = 1; i < k; ++i) {
      term *= x / i;
      sum += term;
    }
    return 1.0 - std::exp(-x) * sum;
  };
  double lo = 0, hi = k + 10.0 * std::sqrt(static_cast<double>(k)) + 10;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < 0.5 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

void fft_of_windowed(std::span<const cfloat> in, std::span<cfloat> out, int n) {
  // Only used by the background builder: one plan per call is fine off the per-frame path.
  fft_buffer a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
  fftwf_plan plan;
  {
    std::lock_guard<std::mutex> lock(fftw_planner_mutex());
    plan = fftwf_plan_dft_1d(n, fc(a.data()), fc(b.data()), FFTW_FORWARD, FFTW_ESTIMATE);
  }
  const std::size_t chans = in.size() / static_cast<std::size_t>(n);
  for (std::size_t c = 0; c < chans; ++c) {
    std::copy_n(in.data() + c * n, n, a.data());
    fftwf_execute(plan);
    std::copy_n(b.data(), n, out.data() + c * n);
  }
  std::lock_guard<std::mutex> lock(fftw_planner_mutex());
  fftwf_destroy_plan(plan);
}

}  // namespace

std::mutex& fftw_planner_mutex() {
  static std::mutex m;
  return m;
}

std::string processing_id(const processing_options& o) {
  return std::string("range=") + to_string(o.range_window) + ";doppler=" + to_string(o.doppler_window) +
         ";rd=noncoherent-sum;snr=dtft-peak/mean-free-cells";
}

// The mean over frames × loops of each channel's chirp, accumulated in double in (frame, loop,
// channel) order whatever the chirps come from, so the cube and the streamed model agree bit for bit.
template <class ChirpAt>
background_model background_model::from_chirps(int channels, int samples, int frames, int loops, window_kind window,
                                               ChirpAt&& chirp_at) {
  background_model m;
  m.channels_ = channels;
  m.samples_ = samples;
  m.window_ = window;
  m.chirps_ = frames * loops;
  const int n = samples;
  const auto w = make_window(window, n);
  std::vector<std::complex<double>> acc(static_cast<std::size_t>(channels) * n);
  for (int f = 0; f < frames; ++f) {
    for (int l = 0; l < loops; ++l) {
      for (int v = 0; v < channels; ++v) {
        const cfloat* x = chirp_at(f, l, v);
        auto* a = acc.data() + static_cast<std::size_t>(v) * n;
        for (int i = 0; i < n; ++i) a[i] += std::complex<double>(x[i]);
      }
    }
  }
  m.time_.resize(acc.size());
  const double inv = 1.0 / m.chirps_;
  for (std::size_t i = 0; i < acc.size(); ++i) {
    m.time_[i] = cfloat(acc[i] * (inv * w[i % static_cast<std::size_t>(n)]));
  }
  m.spectrum_.resize(acc.size());
  fft_of_windowed(m.time_, m.spectrum_, n);
  return m;
}

result<background_model> build_background_model(const radar_cube& bg, const radar_config& cfg, window_kind window) {
  const auto& d = cfg.derived;
  if (bg.channels != d.num_virtual || bg.samples != d.num_samples) {
    return fail(error_kind::mismatch, "background capture has " + std::to_string(bg.channels) + " channels x " +
                                          std::to_string(bg.samples) + " samples, the config (" + cfg.source + ") " +
                                          std::to_string(d.num_virtual) + " x " + std::to_string(d.num_samples));
  }
  if (bg.frames <= 0 || bg.loops <= 0 || bg.data.size() != static_cast<std::size_t>(bg.frames) * bg.frame_size()) {
    return fail(error_kind::invalid_argument, "background capture is empty");
  }
  return background_model::from_chirps(bg.channels, bg.samples, bg.frames, bg.loops, window,
                                        [&bg](int f, int l, int v) { return &bg.at(f, l, v, 0); });
}

result<background_model> build_background_model(frame_source& bg, const radar_config& cfg, const capture_layout& layout,
                                                 window_kind window) {
  const auto& d = cfg.derived;
  if (bg.frames() == 0 || d.num_loops <= 0) return fail(error_kind::invalid_argument, "background capture is empty");
  const std::size_t n = static_cast<std::size_t>(d.num_samples), v = static_cast<std::size_t>(d.num_virtual);
  std::vector<cfloat> frame(static_cast<std::size_t>(d.num_loops) * v * n);
  int decoded = -1;
  std::optional<error> failed;
  auto m = background_model::from_chirps(
      d.num_virtual, d.num_samples, static_cast<int>(bg.frames()), d.num_loops, window,
      [&](int f, int l, int c) -> const cfloat* {
        if (f != decoded && !failed) {
          // One decode per frame, on its first chirp; an error stops further reads and is returned below.
          auto bytes = bg.frame(static_cast<std::size_t>(f));
          if (!bytes) failed = bytes.error();
          else if (auto r = decode_frame(*bytes, cfg, layout, frame); !r) failed = r.error();
          decoded = f;
        }
        return frame.data() + (static_cast<std::size_t>(l) * v + static_cast<std::size_t>(c)) * n;
      });
  if (failed) return tl::unexpected(*failed);
  return m;
}

frame_processor::frame_processor(std::unique_ptr<impl> p) : p_(std::move(p)) {}
frame_processor::frame_processor(frame_processor&&) noexcept = default;
frame_processor& frame_processor::operator=(frame_processor&&) noexcept = default;
frame_processor::~frame_processor() = default;

result<frame_processor> frame_processor::create(const radar_config& cfg, const processing_options& o,
                                                const background_model* background) {
  const auto& d = cfg.derived;
  if (d.num_samples < 2 || d.num_loops < 1 || d.num_virtual < 1 ||
      static_cast<int>(cfg.channels.size()) != d.num_virtual) {
    return fail(error_kind::invalid_config, cfg.source + ": need >= 2 samples, >= 1 loop and a channel table (got " +
                                                std::to_string(d.num_samples) + " samples, " + std::to_string(d.num_loops) +
                                                " loops, " + std::to_string(d.num_virtual) + " channels)");
  }
  if (!(d.wavelength_m > 0) || !(d.range_bin_m > 0) || !(d.loop_period_s > 0) || !(d.chirp_period_s > 0)) {
    return fail(error_kind::invalid_config, cfg.source + ": derived wavelength, range bin or chirp period missing");
  }
  if (o.angle_fft_size < 2 || o.angle_fft_size > 4096) {
    return fail(error_kind::invalid_argument, "angle_fft_size must be in 2..4096 (got " + std::to_string(o.angle_fft_size) + ")");
  }
  if (!(o.capon_loading >= 0)) return fail(error_kind::invalid_argument, "capon_loading must be >= 0");

  auto p = std::make_unique<impl>();
  impl& s = *p;
  s.opt = o;
  s.n = d.num_samples;
  s.l = d.num_loops;
  s.v = d.num_virtual;
  s.zd = s.l / 2;
  s.m = o.angle_fft_size;
  s.range_bin_m = d.range_bin_m;
  s.velocity_bin_mps = d.wavelength_m / (2.0 * s.l * d.loop_period_s);
  s.chirp_period_s = d.chirp_period_s;
  s.loop_period_s = d.loop_period_s;
  int slots = 1;
  for (const auto& ch : cfg.channels) {
    s.slot.push_back(ch.slot);
    slots = std::max(slots, ch.slot + 1);
  }
  s.slot_comp.assign(static_cast<std::size_t>(slots), cfloat(1, 0));

  // Azimuth ULA and its place on the zero-padded FFT grid.
  s.az = cfg.azimuth_channels();
  if (static_cast<int>(s.az.size()) > max_array_elements) s.az.resize(max_array_elements);
  if (!s.az.empty()) {
    std::vector<double> x;
    for (int ch : s.az) x.push_back(cfg.channels[static_cast<std::size_t>(ch)].x_m);
    auto arr = make_linear_array(x, d.wavelength_m);
    if (!arr) return tl::unexpected(arr.error());
    s.az_array = std::move(*arr);
  }
  if (s.az.size() >= 2) {
    const auto& x = s.az_array.x_m;
    double dmin = std::numeric_limits<double>::infinity();
    for (std::size_t i = 1; i < x.size(); ++i) dmin = std::min(dmin, x[i] - x[i - 1]);
    if (!(dmin > 0)) return fail(error_kind::invalid_config, cfg.source + ": two azimuth channels share a position");
    for (double xi : x) {
      const double q = (xi - x[0]) / dmin;
      const int idx = static_cast<int>(std::lround(q));
      if (std::fabs(q - idx) > 1e-3) {
        return fail(error_kind::invalid_config, cfg.source + ": azimuth channels are not on a uniform grid");
      }
      if (idx >= s.m) {
        return fail(error_kind::invalid_argument, "angle_fft_size " + std::to_string(s.m) +
                                                      " is shorter than the azimuth aperture (" + std::to_string(idx + 1) + " elements)");
      }
      s.az_index.push_back(idx);
    }
    // u = sinθ of FFT bin m (backward FFT, so a(θ)'s phase −2π·x·u/λ lands at +u).
    for (int c = 0; c < s.m; ++c) {
      const int mm = c - s.m / 2;
      const double u = mm * d.wavelength_m / (s.m * dmin);
      if (std::fabs(u) > 1.0) continue;
      s.ra_bins.push_back(((mm % s.m) + s.m) % s.m);
      s.ra_u.push_back(u);
      s.angle_axis.push_back(s.angle_of_u(u));
    }
  }
  if (s.ra_bins.empty()) s.angle_axis.assign(1, 0.0);
  for (std::size_t c = 0; c < s.ra_bins.size(); ++c) {
    if (c == 0 || s.ra_bins[c] != s.ra_bins[c - 1] + 1) {
      s.run_col.push_back(static_cast<int>(c));
      s.run_bin.push_back(s.ra_bins[c]);
    }
  }
  s.run_col.push_back(static_cast<int>(s.ra_bins.size()));
  if (s.az.size() >= 2) {
    auto g = doa_grid::create(s.az_array, doa_options{});
    if (g) s.grid.emplace(std::move(*g));
  }

  const std::vector<float> range_win = make_window(o.range_window, s.n);
  for (float w : range_win) s.range_win2.insert(s.range_win2.end(), {w, w});
  const std::vector<float> doppler_win = make_window(o.doppler_window, s.l);
  s.rg = gains_of(range_win);
  s.dg = gains_of(doppler_win);
  s.dmod.resize(static_cast<std::size_t>(s.l));
  for (int i = 0; i < s.l; ++i) {
    // Multiplying by e^{j2π·(L/2)·l/L} shifts the spectrum by L/2: index L/2 becomes zero Doppler.
    // For even L that is (−1)^l, exactly real (the polar form would leave ~1e-16 imaginary parts).
    const double w = doppler_win[static_cast<std::size_t>(i)];
    s.dmod[static_cast<std::size_t>(i)] =
        s.l % 2 == 0 ? cfloat(static_cast<float>(i % 2 ? -w : w), 0.0f) : cfloat(std::polar(w, two_pi * s.zd * i / s.l));
  }

  const std::size_t cube = static_cast<std::size_t>(s.l) * s.v * s.n;
  s.windowed = fft_buffer(cube);
  s.range = fft_buffer(cube);
  s.doppler = fft_buffer(cube);
  s.block = fft_buffer(static_cast<std::size_t>(s.l) * s.n);  // one channel
  s.block_stride = s.n + 4;
  s.block2 = fft_buffer(static_cast<std::size_t>(s.l) * s.block_stride);
  s.row = fft_buffer(static_cast<std::size_t>(s.n));
  s.zd_col = fft_buffer(static_cast<std::size_t>(s.v) * s.n);
  s.cfg = cfg;
  s.keep_windowed.assign(static_cast<std::size_t>(s.v), 0);
  for (int ch : s.az) s.keep_windowed[static_cast<std::size_t>(ch)] = 1;
  s.ra_in = fft_buffer(static_cast<std::size_t>(s.n) * s.m);
  s.ra_out = fft_buffer(static_cast<std::size_t>(s.n) * s.m);
  s.det_in = fft_buffer(static_cast<std::size_t>(s.m));
  s.det_out = fft_buffer(static_cast<std::size_t>(s.m));
  const std::size_t vn = static_cast<std::size_t>(s.v) * s.n;
  s.z_in = fft_buffer(vn);
  s.z_time = fft_buffer(vn);
  s.z_pad = fft_buffer(vn);
  s.z_pad_f = fft_buffer(vn);
  for (int i = 0; i < s.n; ++i) s.half_bin.push_back(cfloat(std::polar(1.0, -pi * i / s.n)));
  s.ac_in = fft_buffer(2 * static_cast<std::size_t>(s.n));
  s.ac_out = fft_buffer(2 * static_cast<std::size_t>(s.n));
  {
    std::lock_guard<std::mutex> lock(fftw_planner_mutex());
    const unsigned flags = o.fftw_measure ? FFTW_MEASURE : FFTW_ESTIMATE;
    int nn = s.n, ll = s.l, mm = s.m;
    // One channel's block at a time (executed on every channel with fftwf_execute_dft): a
    // channel's chirps stay in L2 from windowing to the RD map instead of streaming the whole
    // cube through memory once per step. Blocks whose size breaks SIMD alignment plan unaligned.
    const std::size_t block_bytes = static_cast<std::size_t>(s.l) * s.n * sizeof(cfloat);
    const unsigned bflags = flags | (block_bytes % 64 ? FFTW_UNALIGNED : 0u);
    // Range FFT from the windowed block into a second L2-resident block (out of place: FFTW's
    // in-place batched plan copies through a buffer), whose rows are padded by 4 samples: the
    // Doppler FFT reads it down the columns, and a power-of-two row stride (2 KB for N = 256)
    // maps all 32 rows of a column onto the same few L1 sets (measured: 32 → 26 µs per frame).
    const int rs = s.block_stride;
    s.range_plan = fftwf_plan_many_dft(1, &nn, s.l, fc(s.block.data()), nullptr, 1, s.n,
                                       fc(s.block2.data()), nullptr, 1, rs, FFTW_FORWARD, flags);
    // Reads the loop × range block down its columns and writes range × Doppler: FFTW does the
    // corner turn inside the transform, as fast as a contiguous plan and without a copy pass.
    s.doppler_plan = fftwf_plan_many_dft(1, &ll, s.n, fc(s.block2.data()), nullptr, rs, 1,
                                         fc(s.doppler.data()), nullptr, 1, s.l, FFTW_FORWARD, bflags);
    s.range_oop_plan = fftwf_plan_many_dft(1, &nn, s.l, fc(s.windowed.data()), nullptr, 1, s.n,
                                           fc(s.range.data()), nullptr, 1, s.n, FFTW_FORWARD, bflags);
    s.ra_plan = fftwf_plan_many_dft(1, &mm, s.n, fc(s.ra_in.data()), nullptr, 1, s.m, fc(s.ra_out.data()),
                                    nullptr, 1, s.m, FFTW_BACKWARD, flags);
    s.det_plan = fftwf_plan_dft_1d(s.m, fc(s.det_in.data()), fc(s.det_out.data()), FFTW_BACKWARD, flags);
    int n2 = 2 * s.n;
    s.z_plan = fftwf_plan_many_dft(1, &nn, s.v, fc(s.z_in.data()), nullptr, 1, s.n, fc(s.z_time.data()), nullptr,
                                   1, s.n, FFTW_BACKWARD, flags);
    s.z_pad_plan = fftwf_plan_many_dft(1, &nn, s.v, fc(s.z_pad.data()), nullptr, 1, s.n, fc(s.z_pad_f.data()),
                                       nullptr, 1, s.n, FFTW_FORWARD, flags);
    s.ac_plan = fftwf_plan_dft_1d(n2, fc(s.ac_in.data()), fc(s.ac_out.data()), FFTW_BACKWARD, flags);
  }
  if (!s.range_plan || !s.doppler_plan || !s.range_oop_plan || !s.ra_plan || !s.det_plan || !s.z_plan ||
      !s.z_pad_plan || !s.ac_plan) {
    return fail(error_kind::internal, "FFTW could not plan the transforms");
  }
  // FFTW_MEASURE scribbles on the arrays; the zero padding of the angle FFT inputs must be real zeros.
  s.ra_in.zero();
  s.det_in.zero();

  s.bg_time.assign(static_cast<std::size_t>(s.v) * s.n, cfloat{});
  s.bg_spec.assign(static_cast<std::size_t>(s.v) * s.n, cfloat{});
  s.rd.rows = s.n;
  s.rd.cols = s.l;
  s.rd.values.assign(static_cast<std::size_t>(s.n) * s.l, 0.0f);
  s.ra.rows = s.n;
  s.ra.cols = static_cast<int>(s.angle_axis.size());
  s.ra.values.assign(static_cast<std::size_t>(s.n) * s.ra.cols, 0.0f);

  cfar_options co = o.cfar;
  if (co.looks <= 0) co.looks = s.v;
  auto cf = cfar_detector::create(s.n, s.l, co);
  if (!cf) return tl::unexpected(cf.error());
  s.cfar.emplace(std::move(*cf));
  s.opt.cfar.looks = co.looks;
  s.dets.reserve(static_cast<std::size_t>(std::max(1, co.max_detections)));

  for (int k = 0; k < s.n; ++k) s.range_axis.push_back(k * s.range_bin_m);
  for (int dd = 0; dd < s.l; ++dd) s.velocity_axis.push_back((dd - s.zd) * s.velocity_bin_mps);

  s.kernel_re2.assign(2 * static_cast<std::size_t>(s.n), 0.0f);
  s.kernel_im2.assign(2 * static_cast<std::size_t>(s.n), 0.0f);
  s.ac_sum.assign(2 * static_cast<std::size_t>(s.n), 0.0f);
  s.rho_re.assign(static_cast<std::size_t>(s.n) + 8, 0.0);
  s.rho_im.assign(static_cast<std::size_t>(s.n) + 8, 0.0);
  s.snap.assign(s.az.size() * static_cast<std::size_t>(s.l), cfloat{});
  s.bg_k.assign(s.az.size(), cfloat{});
  s.scratch.assign(static_cast<std::size_t>(s.n) * s.l, 0.0f);
  s.mask.assign(static_cast<std::size_t>(s.n) * s.l, 0);
  s.row_excl.assign(static_cast<std::size_t>(s.n), 0);
  // Noise cells: inside the noise range interval and away from zero Doppler, where static
  // clutter (and the static target) lives.
  const double r_lo = o.noise_min_range_m > 0 ? o.noise_min_range_m : 2 * s.range_bin_m;
  const double r_hi = o.noise_max_range_m > 0 ? o.noise_max_range_m
                                              : (d.max_range_usable_m > 0 ? d.max_range_usable_m : s.n * s.range_bin_m);
  s.noise_row0 = std::clamp(static_cast<int>(std::ceil(r_lo / s.range_bin_m - 1e-9)), 0, s.n - 1);
  s.noise_row1 = std::clamp(static_cast<int>(std::floor(r_hi / s.range_bin_m + 1e-9)), s.noise_row0, s.n - 1);
  s.base_mask.assign(static_cast<std::size_t>(s.n) * s.l, 1);
  for (int k = 0; k < s.n; ++k) {
    for (int dd = 0; dd < s.l; ++dd) {
      int dz = std::abs(dd - s.zd);
      dz = std::min(dz, s.l - dz);
      if (k < s.noise_row0 || k > s.noise_row1 || dz <= o.zero_doppler_guard) {
        s.base_mask[static_cast<std::size_t>(k) * s.l + dd] = 0;
      }
    }
  }
  for (int dd = 0; dd < s.l; ++dd) {  // the allowed columns of a noise row, as runs
    const bool ok = s.base_mask[static_cast<std::size_t>(s.noise_row0) * s.l + dd] != 0;
    const bool prev = dd > 0 && s.base_mask[static_cast<std::size_t>(s.noise_row0) * s.l + dd - 1] != 0;
    if (ok && !prev) s.base_runs.push_back(dd);
    if (!ok && prev) s.base_runs.push_back(dd);
  }
  if (s.base_runs.size() % 2) s.base_runs.push_back(s.l);
  s.median_to_mean = co.looks / gamma_median(co.looks);

  frame_processor fp(std::move(p));
  if (background) {
    auto r = fp.set_background(*background);
    if (!r) return tl::unexpected(r.error());
  }
  return fp;
}

result<void> frame_processor::set_background(const background_model& bg) {
  impl& s = *p_;
  if (bg.channels() != s.v || bg.samples() != s.n) {
    return fail(error_kind::mismatch, "background model has " + std::to_string(bg.channels()) + " channels x " +
                                          std::to_string(bg.samples()) + " samples, the frames have " +
                                          std::to_string(s.v) + " x " + std::to_string(s.n));
  }
  if (bg.window() != s.opt.range_window) {
    return fail(error_kind::mismatch, std::string("background model was built with the ") + to_string(bg.window()) +
                                          " window, processing uses " + to_string(s.opt.range_window));
  }
  std::copy(bg.mean_windowed_chirp().begin(), bg.mean_windowed_chirp().end(), s.bg_time.begin());
  std::copy(bg.mean_spectrum().begin(), bg.mean_spectrum().end(), s.bg_spec.begin());
  s.has_bg = true;
  return {};
}

void frame_processor::clear_background() {
  std::fill(p_->bg_time.begin(), p_->bg_time.end(), cfloat{});
  std::fill(p_->bg_spec.begin(), p_->bg_spec.end(), cfloat{});
  p_->has_bg = false;
}

bool frame_processor::has_background() const { return p_->has_bg; }

const power_map& frame_processor::rd_map() const { return p_->rd; }
const power_map& frame_processor::ra_map() const { return p_->ra; }
std::span<const detection> frame_processor::detections() const { return p_->dets; }
bool frame_processor::detections_overflowed() const { return p_->cfar->overflowed(); }
std::span<const double> frame_processor::range_axis_m() const { return p_->range_axis; }
std::span<const double> frame_processor::velocity_axis_mps() const { return p_->velocity_axis; }
std::span<const double> frame_processor::angle_axis_deg() const { return p_->angle_axis; }
int frame_processor::zero_doppler_bin() const { return p_->zd; }
float frame_processor::peak_adc_amplitude() const { return p_->peak_adc; }
const linear_array& frame_processor::azimuth() const { return p_->az_array; }
const cfar_detector& frame_processor::cfar() const { return *p_->cfar; }
const processing_options& frame_processor::options() const { return p_->opt; }
window_gains frame_processor::range_window_gains() const { return p_->rg; }
window_gains frame_processor::doppler_window_gains() const { return p_->dg; }
int frame_processor::num_samples() const { return p_->n; }
int frame_processor::num_loops() const { return p_->l; }
int frame_processor::num_channels() const { return p_->v; }

}  // namespace llmaterial::dsp
