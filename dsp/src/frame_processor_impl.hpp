#pragma once
// The private half of frame_processor (frame_processor.hpp), shared by its stage files and by
// nothing else: the state (frame_processor::impl), the FFTW-aligned buffer, and the declarations of
// the SIMD hot loops (frame_processor_kernels.cpp).
//
//   frame_processor.cpp          create(): checks, planning, buffers; the background model; accessors
//   frame_processor_run.cpp      the fused decode + window + background → range → Doppler → RD chain
//   frame_processor_detect.cpp   CFAR on the RD map and target selection
//   frame_processor_measure.cpp  re-peak, Doppler and sub-bin range refinement, noise floor, DoA
//   frame_processor_angle.cpp    the range–angle map
//   frame_processor_kernels.cpp  the hot loops (target_clones: AVX2 and baseline bodies)
//
// Allocation rule: every std::vector below is sized in create() (or build_background_model) and
// only indexed afterwards; per-frame methods use clear()/push_back within reserved capacity,
// FFTW plans made once, and Eigen types of fixed capacity (beamforming.hpp). The unit test
// FrameProcessor.PerFrameCallsDoNotAllocate counts operator new calls to hold us to it.
#include "llmaterial/dsp/frame_processor.hpp"

#include <fftw3.h>
#if defined(__x86_64__) || defined(__i386__)
#define LLM_X86 1
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <optional>
#include <vector>

namespace llmaterial::dsp {

namespace detail {

constexpr double pi = 3.14159265358979323846;
constexpr double two_pi = 2.0 * pi;

inline fftwf_complex* fc(cfloat* p) { return reinterpret_cast<fftwf_complex*>(p); }

// FFTW-aligned complex buffer (SIMD codelets need 16/32-byte alignment; std::vector gives 16).
class fft_buffer {
 public:
  fft_buffer() = default;
  explicit fft_buffer(std::size_t n) : n_(n) {
    p_ = reinterpret_cast<cfloat*>(fftwf_alloc_complex(n > 0 ? n : 1));
    std::fill(p_, p_ + n_, cfloat{});
  }
  fft_buffer(fft_buffer&& o) noexcept : p_(o.p_), n_(o.n_) { o.p_ = nullptr; o.n_ = 0; }
  fft_buffer& operator=(fft_buffer&& o) noexcept {
    std::swap(p_, o.p_);
    std::swap(n_, o.n_);
    return *this;
  }
  fft_buffer(const fft_buffer&) = delete;
  fft_buffer& operator=(const fft_buffer&) = delete;
  ~fft_buffer() { if (p_) fftwf_free(p_); }
  cfloat* data() { return p_; }
  const cfloat* data() const { return p_; }
  std::size_t size() const { return n_; }
  cfloat& operator[](std::size_t i) { return p_[i]; }
  const cfloat& operator[](std::size_t i) const { return p_[i]; }
  void zero() { std::fill(p_, p_ + n_, cfloat{}); }

 private:
  cfloat* p_ = nullptr;
  std::size_t n_ = 0;
};

// Plain complex multiply: std::complex's operator* guards against NaN/inf with a slow path.
inline cfloat cmul(cfloat a, cfloat b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}
inline float norm2(cfloat a) { return a.real() * a.real() + a.imag() * a.imag(); }

// ---- hot loops (frame_processor_kernels.cpp; their contracts are stated there) ----------------
float window_chirp(const float* x, const float* w2, const float* b, float* y, float* z, std::size_t len, float cr,
                   float ci);
#if defined(LLM_X86)
__attribute__((target("avx2"))) float window_block_avx2(const std::byte* in, std::size_t n, __m128i shuffle,
                                                         const float* w2, const float* b, float* y, float* z,
                                                         float cr, float ci, bool& rails);
bool block_shuffle(const capture_layout& layout, __m128i& out);
bool cpu_has_avx2();
#endif  // LLM_X86
void accumulate_power(const cfloat* c, float* rd, std::size_t n, bool first);
void accumulate_power_grouped(const cfloat* c, float* rd, std::size_t n, bool first);
void unpermute_groups(float* rd, std::size_t n);
void scaled_power(const cfloat* c, float* out, std::size_t n, float scale);
cfloat dot_kernel(const cfloat* xc, const float* kr2, const float* ki2, std::size_t n);
void dot_kernel4(const cfloat* xc, std::size_t stride, const float* kr2, const float* ki2, std::size_t n, cfloat* out);
double trig_sum(const double* re, const double* im, int n, double c1, double s1);

}  // namespace detail

struct frame_processor::impl {
  processing_options opt;
  int n = 0, l = 0, v = 0, zd = 0, m = 0;  // samples, loops, channels, zero-Doppler bin, angle FFT
  double range_bin_m = 0, velocity_bin_mps = 0, chirp_period_s = 0, loop_period_s = 0;
  std::vector<int> slot;         // TDM slot of each virtual channel
  std::vector<int> az;           // azimuth channels, sorted by x
  std::vector<int> az_index;     // their positions on the FFT grid
  linear_array az_array;
  std::optional<doa_grid> grid;  // the default doa_options grid on az_array (config-only work)
  std::vector<int> ra_bins;      // FFT bin of each RA column
  // ra_bins as runs of consecutive bins: columns [run_col[j], run_col[j + 1]) are bins
  // run_bin[j], run_bin[j] + 1, ... (two runs: the negative then the non-negative frequencies).
  std::vector<int> run_col, run_bin;
  std::vector<double> ra_u;      // u = sinθ of each RA column
  std::vector<float> range_win2;  // the range window duplicated per I/Q component
  std::vector<cfloat> dmod;      // Doppler window × fftshift modulation
  window_gains rg, dg;

  // windowed: range-windowed chirps (channel × loop × sample) of the azimuth channels, for the
  // DoA snapshots; block: one channel's FFT work block (loop × sample, then range FFT in place);
  // doppler: channel × range × Doppler; range: per-loop range spectra, only filled on demand
  // (Capon RA map).
  detail::fft_buffer windowed, range, doppler, block, block2, ra_in, ra_out, det_in, det_out;
  int block_stride = 0;  // row stride of block2 (range spectra, loop × range), N + 4
  // Sub-bin range refinement: z_in = the RD cube's row at the target's Doppler bin / N, z_time
  // its IDFT, z_pad = z_time·e^{−jπn/N} (half_bin), z_pad_f its DFT (the odd bins of the 2N-point
  // DFT), ac_in/ac_out the channel-summed 2N-point power spectrum and its autocorrelation.
  detail::fft_buffer z_in, z_time, z_pad, z_pad_f, ac_in, ac_out;
  std::vector<cfloat> half_bin;
  radar_config cfg;                             // for process_capture's layout check
  std::optional<capture_layout> checked_layout;  // the last layout validate_layout accepted
  detail::fft_buffer row;                       // one decoded chirp (process_capture)
  std::vector<cfloat> staging;                  // a decoded frame (interleaved layouts only)
  fftwf_plan range_plan = nullptr, doppler_plan = nullptr, ra_plan = nullptr, det_plan = nullptr;
  fftwf_plan range_oop_plan = nullptr;  // windowed → range, for the Capon RA map
  fftwf_plan z_plan = nullptr, z_pad_plan = nullptr, ac_plan = nullptr;
  std::vector<std::uint8_t> keep_windowed;  // per channel: an azimuth channel (DoA, Capon RA map)
  // The zero-Doppler column of `doppler` (channel × range), copied while each channel's block is
  // still in L2: the RA map and a static target's sub-bin range read it contiguously.
  detail::fft_buffer zd_col;
  bool range_valid = false;                 // `range` holds the last frame's spectra

  bool has_bg = false;
  std::vector<cfloat> bg_time, bg_spec;

  power_map rd, ra;
  std::optional<cfar_detector> cfar;
  std::vector<detection> dets;
  std::vector<double> range_axis, velocity_axis, angle_axis;
  float peak_adc = 0;

  // measurement scratch
  std::vector<cfloat> snap;
  std::vector<float> kernel_re2, kernel_im2;  // the kernel's parts, each duplicated per component
  // Channel-summed autocorrelation of z, lags 0..N−1, as real and imaginary parts (zero-padded
  // by 8 for trig_sum).
  std::vector<double> rho_re, rho_im;
  std::vector<float> ac_sum;  // Σ_v |DFT_2N(z_v)|²
  std::vector<cfloat> bg_k;
  std::vector<std::uint8_t> base_mask, mask;  // 1 = may serve as a noise cell
  std::vector<int> base_runs;  // [begin, end) column pairs allowed in a noise row of base_mask
  std::vector<std::uint8_t> row_excl;
  mutable std::vector<float> scratch;
  std::vector<cfloat> slot_comp;
  int noise_row0 = 0, noise_row1 = 0;  // inclusive rows allowed as noise cells
  double median_to_mean = 1;           // mean/median of a Gamma(looks) cell

  ~impl() {
    std::lock_guard<std::mutex> lock(fftw_planner_mutex());
    for (auto* p : {range_plan, doppler_plan, ra_plan, det_plan, range_oop_plan, z_plan, z_pad_plan, ac_plan}) {
      if (p) fftwf_destroy_plan(p);
    }
  }

  std::size_t dop_index(int ch, int k, int d) const {
    return (static_cast<std::size_t>(ch) * n + k) * l + d;
  }
  // TDM phase of each slot for Doppler frequency (in bins, signed) m_bins: exp(−j·2π·f_D·k·Tc).
  void fill_slot_comp(double m_bins) {
    const double fd_hz = m_bins / (l * loop_period_s);
    for (std::size_t k = 0; k < slot_comp.size(); ++k) {
      const double ph = opt.tdm_compensation ? -detail::two_pi * fd_hz * static_cast<double>(k) * chirp_period_s : 0.0;
      slot_comp[k] = cfloat(static_cast<float>(std::cos(ph)), static_cast<float>(std::sin(ph)));
    }
  }
  // e^{−j2π·kf·n/N}, by a double-precision recurrence (no sincos per sample).
  void fill_kernel(double kf) {
    const double rr = std::cos(-detail::two_pi * kf / n), ri = std::sin(-detail::two_pi * kf / n);
    double wr = 1.0, wi = 0.0;
    for (int i = 0; i < n; ++i) {
      const cfloat k(static_cast<float>(wr), static_cast<float>(wi));
      kernel_re2[2 * static_cast<std::size_t>(i)] = kernel_re2[2 * static_cast<std::size_t>(i) + 1] = k.real();
      kernel_im2[2 * static_cast<std::size_t>(i)] = kernel_im2[2 * static_cast<std::size_t>(i) + 1] = k.imag();
      const double t = wr * rr - wi * ri;
      wi = wr * ri + wi * rr;
      wr = t;
      if ((i & 63) == 63) {  // bound rounding drift
        const double a = -detail::two_pi * kf * (i + 1) / n;
        wr = std::cos(a);
        wi = std::sin(a);
      }
    }
  }
  // Σ_v |DTFT of z_v at kf|² = Σ_m ρ[m]·e^{−j2π·kf·m/N} = ρ₀ + 2·Re Σ_{m≥1} ρ_m·e^{−j2π·kf·m/N}:
  // the RD power at (fractional range, this Doppler bin) from N lags instead of V·N samples.
  double dtft_power(double kf) const {
    const double ang = -detail::two_pi * kf / n;
    return rho_re[0] + 2.0 * detail::trig_sum(rho_re.data(), rho_im.data(), n, std::cos(ang), std::sin(ang));
  }
  double angle_of_u(double u) const { return std::asin(std::clamp(u, -1.0, 1.0)) * 180.0 / detail::pi; }
  // Bartlett angle of one RD cell from the zero-padded FFT (parabolic interpolation in dB).
  bool cell_angle(int k, int d, double& angle_deg) {
    if (az.size() < 2 || ra_bins.empty()) return false;
    fill_slot_comp(d - zd);
    for (std::size_t i = 0; i < az.size(); ++i) {
      det_in[static_cast<std::size_t>(az_index[i])] =
          detail::cmul(doppler[dop_index(az[i], k, d)], slot_comp[static_cast<std::size_t>(slot[static_cast<std::size_t>(az[i])])]);
    }
    fftwf_execute(det_plan);
    int best = 0;
    float best_p = -1;
    for (std::size_t c = 0; c < ra_bins.size(); ++c) {
      const float p = detail::norm2(det_out[static_cast<std::size_t>(ra_bins[c])]);
      if (p > best_p) {
        best_p = p;
        best = static_cast<int>(c);
      }
    }
    double u = ra_u[static_cast<std::size_t>(best)];
    if (best > 0 && best + 1 < static_cast<int>(ra_bins.size())) {
      const double a = 10 * std::log10(detail::norm2(det_out[static_cast<std::size_t>(ra_bins[best - 1])]) + 1e-30);
      const double b = 10 * std::log10(best_p + 1e-30);
      const double c = 10 * std::log10(detail::norm2(det_out[static_cast<std::size_t>(ra_bins[best + 1])]) + 1e-30);
      const double den = a - 2 * b + c;
      if (den < 0) u += std::clamp(0.5 * (a - c) / den, -0.5, 0.5) * (ra_u[1] - ra_u[0]);
    }
    angle_deg = angle_of_u(u);
    return true;
  }
};

}  // namespace llmaterial::dsp
