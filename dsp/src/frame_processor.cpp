#include "llmaterial/dsp/frame_processor.hpp"

#include <fftw3.h>
#if defined(__x86_64__) || defined(__i386__)
#define LLM_X86 1
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <iomanip>
#include <limits>
#include <sstream>
#include <string>

// Allocation rule: every std::vector below is sized in create() (or build_background_model) and
// only indexed afterwards; per-frame methods use clear()/push_back within reserved capacity,
// FFTW plans made once, and Eigen types of fixed capacity (beamforming.hpp). The unit test
// FrameProcessor.PerFrameCallsDoNotAllocate counts operator new calls to hold us to it.

namespace llmaterial::dsp {

namespace {

constexpr double pi = 3.14159265358979323846;
constexpr double two_pi = 2.0 * pi;

fftwf_complex* fc(cfloat* p) { return reinterpret_cast<fftwf_complex*>(p); }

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

// ---- hot loops --------------------------------------------------------------------------------
// The library is built for baseline x86-64 (SSE2). The loops below are written on GCC vector
// types and compiled twice (target_clones: an AVX2 body and the SSE2 default, picked once at load
// time by the CPU), so the same binary runs everywhere and uses 256-bit registers where it can.
// Both bodies do the same operations in the same order (no FMA contraction, fixed lane layout),
// so results do not depend on the CPU.
// (-Wpsabi: the 32-byte vector helpers are inlined, never called across an ABI boundary.)
#pragma GCC diagnostic ignored "-Wpsabi"
#if defined(LLMATERIAL_SIMD_BASELINE_ONLY) || !defined(LLM_X86)  // the default bodies only
#define LLM_SIMD_CLONES
#else
#define LLM_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#endif
typedef float v8f __attribute__((vector_size(32)));
typedef double v4d __attribute__((vector_size(32)));

inline v8f load8(const float* p) {
  v8f v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store8(float* p, const v8f& v) { std::memcpy(p, &v, sizeof v); }
inline v4d load4d(const double* p) {
  v4d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// One chirp of one channel: y = x·w (the range-windowed chirp, kept for the DoA snapshots; y may
// be null), z = (y − b)·c, the FFT input: b is the background's mean windowed chirp (the
// subtraction of its spectrum moves before the range FFT, which is linear; done on the raw
// samples the cancellation of strong clutter loses the least precision), c is the chirp's Doppler
// window with the fftshift modulation, a complex scalar (so the Doppler window is applied before
// the range FFT too and no pass over the spectra is needed between the two FFTs).
// `len` floats (2N, interleaved I/Q); `w2` is the range window duplicated per component.
// Returns the largest |component| of x (the saturation report).
LLM_SIMD_CLONES
float window_chirp(const float* x, const float* w2, const float* b, float* y, float* z, std::size_t len, float cr,
                   float ci) {
  const v8f vcr = {cr, cr, cr, cr, cr, cr, cr, cr};
  const v8f vci = {-ci, ci, -ci, ci, -ci, ci, -ci, ci};
  const bool real_c = ci == 0.0f;  // even L: the modulation is (−1)^l, c is real
  v8f pk = {};
  std::size_t i = 0;
  for (; i + 8 <= len; i += 8) {
    const v8f xv = load8(x + i);
    const v8f yv = xv * load8(w2 + i);
    if (y) store8(y + i, yv);
    const v8f uv = yv - load8(b + i);
    if (real_c) {
      store8(z + i, uv * vcr);
    } else {
      const v8f sw = __builtin_shufflevector(uv, uv, 1, 0, 3, 2, 5, 4, 7, 6);
      store8(z + i, uv * vcr + sw * vci);
    }
    const v8f ax = xv < 0 ? -xv : xv;
    pk = pk > ax ? pk : ax;
  }
  float peak = 0;
  for (int j = 0; j < 8; ++j) peak = std::max(peak, pk[j]);
  for (; i < len; i += 2) {
    const float yr = x[i] * w2[i], yi = x[i + 1] * w2[i + 1];
    if (y) {
      y[i] = yr;
      y[i + 1] = yi;
    }
    const float ur = yr - b[i], ui = yi - b[i + 1];
    z[i] = real_c ? ur * cr : ur * cr + ui * -ci;
    z[i + 1] = real_c ? ui * cr : ui * cr + ur * ci;
    peak = std::max({peak, std::fabs(x[i]), std::fabs(x[i + 1])});
  }
  return peak;
}

#if defined(LLM_X86)
// window_chirp fused with the int16 decode of one per-RX block (AVX2, hand-written: GCC's
// generic vectors do not find the pshufb/pmovsxwd/cvtdq2ps sequence). `shuffle` puts one
// 16-byte group of 8 stream words (4 samples) into I Q I Q order (the layout's lane grouping and
// I/Q order, formats.md §2). The arithmetic is window_chirp's, operation for operation, so the
// result is bit-identical to decoding first; `rails` reports whether a component sits at
// −32768 or 32767 (the caller then counts them exactly). n is a multiple of 4.
__attribute__((target("avx2"))) float window_block_avx2(const std::byte* in, std::size_t n, __m128i shuffle,
                                                         const float* w2, const float* b, float* y, float* z,
                                                         float cr, float ci, bool& rails) {
  __m128i vmax = _mm_set1_epi16(-32768), vmin = _mm_set1_epi16(32767);
  const __m256 vcr = _mm256_set1_ps(cr);
  const __m256 vci = _mm256_setr_ps(-ci, ci, -ci, ci, -ci, ci, -ci, ci);
  const bool real_c = ci == 0.0f;
  for (std::size_t i = 0; i < n; i += 4) {
    const __m128i w = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in + 4 * i));
    vmax = _mm_max_epi16(vmax, w);
    vmin = _mm_min_epi16(vmin, w);
    const __m256 x = _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_shuffle_epi8(w, shuffle)));
    const __m256 yv = _mm256_mul_ps(x, _mm256_loadu_ps(w2 + 2 * i));
    if (y) _mm256_storeu_ps(y + 2 * i, yv);
    const __m256 uv = _mm256_sub_ps(yv, _mm256_loadu_ps(b + 2 * i));
    if (real_c) {
      _mm256_storeu_ps(z + 2 * i, _mm256_mul_ps(uv, vcr));
    } else {
      const __m256 sw = _mm256_permute_ps(uv, 0xB1);
      _mm256_storeu_ps(z + 2 * i, _mm256_add_ps(_mm256_mul_ps(uv, vcr), _mm256_mul_ps(sw, vci)));
    }
  }
  // Horizontal max/min of the eight words.
  __m128i mx = _mm_max_epi16(vmax, _mm_shuffle_epi32(vmax, 0x4E));
  mx = _mm_max_epi16(mx, _mm_shuffle_epi32(mx, 0xB1));
  mx = _mm_max_epi16(mx, _mm_shufflelo_epi16(mx, 0xB1));
  __m128i mn = _mm_min_epi16(vmin, _mm_shuffle_epi32(vmin, 0x4E));
  mn = _mm_min_epi16(mn, _mm_shuffle_epi32(mn, 0xB1));
  mn = _mm_min_epi16(mn, _mm_shufflelo_epi16(mn, 0xB1));
  const int hi = static_cast<std::int16_t>(_mm_extract_epi16(mx, 0));
  const int lo = static_cast<std::int16_t>(_mm_extract_epi16(mn, 0));
  rails = hi == 32767 || lo == -32768;
  return static_cast<float>(std::max(std::abs(hi), std::abs(lo)));
}

// pshufb control for window_block_avx2: output word j ← input word order[j].
__m128i word_shuffle(const int (&order)[8]) {
  alignas(16) std::int8_t b[16];
  for (int j = 0; j < 8; ++j) {
    b[2 * j] = static_cast<std::int8_t>(2 * order[j]);
    b[2 * j + 1] = static_cast<std::int8_t>(2 * order[j] + 1);
  }
  return _mm_load_si128(reinterpret_cast<const __m128i*>(b));
}

// The shuffle for a per-RX block layout, or false for the channel-interleaved ones.
bool block_shuffle(const capture_layout& layout, __m128i& out) {
  if (layout.interleaved) return false;
  const bool q = layout.iq == iq_order::q_first;
  static constexpr int delaned_i[8] = {0, 1, 2, 3, 4, 5, 6, 7}, delaned_q[8] = {1, 0, 3, 2, 5, 4, 7, 6};
  static constexpr int raw2_i[8] = {0, 2, 1, 3, 4, 6, 5, 7}, raw2_q[8] = {2, 0, 3, 1, 6, 4, 7, 5};
  static constexpr int raw4_i[8] = {0, 4, 1, 5, 2, 6, 3, 7}, raw4_q[8] = {4, 0, 5, 1, 6, 2, 7, 3};
  if (layout.lanes == lane_layout::delaned) out = word_shuffle(q ? delaned_q : delaned_i);
  else if (layout.num_lanes == 2) out = word_shuffle(q ? raw2_q : raw2_i);
  else if (layout.num_lanes == 4) out = word_shuffle(q ? raw4_q : raw4_i);
  else return false;
  return true;
}

bool cpu_has_avx2() {
#if defined(LLMATERIAL_SIMD_BASELINE_ONLY)
  return false;
#else
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
#endif
}
#endif  // LLM_X86

// |c|² of 8 complex values at f (16 floats). Grouped: the cells in the order 0 1 4 5 2 3 6 7 (what
// the in-lane shuffles give, without the cross-lane ones). Inlined into each SIMD clone below.
template <bool Grouped>
[[gnu::always_inline]] inline v8f power8(const float* f) {
  const v8f a = load8(f), b = load8(f + 8);
  const v8f a2 = a * a, b2 = b * b;
  if constexpr (Grouped) {
    return __builtin_shufflevector(a2, b2, 0, 2, 8, 10, 4, 6, 12, 14) +
           __builtin_shufflevector(a2, b2, 1, 3, 9, 11, 5, 7, 13, 15);
  } else {
    return __builtin_shufflevector(a2, b2, 0, 2, 4, 6, 8, 10, 12, 14) +
           __builtin_shufflevector(a2, b2, 1, 3, 5, 7, 9, 11, 13, 15);
  }
}

// rd[i] = (first ? 0 : rd[i]) + |c[i]|² over `n` complex values.
template <bool Grouped>
[[gnu::always_inline]] inline void accumulate_power_body(const cfloat* c, float* rd, std::size_t n, bool first) {
  const float* f = reinterpret_cast<const float*>(c);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const v8f p = power8<Grouped>(f + 2 * i);
    store8(rd + i, first ? p : load8(rd + i) + p);
  }
  for (; i < n; ++i) rd[i] = (first ? 0.0f : rd[i]) + norm2(c[i]);
}

LLM_SIMD_CLONES
void accumulate_power(const cfloat* c, float* rd, std::size_t n, bool first) {
  accumulate_power_body<false>(c, rd, n, first);
}

// accumulate_power with the RD cells of each group of 8 in power8<true>'s order; unpermute_groups
// restores the order once after the last channel. The tail beyond the last full group stays in
// natural order.
LLM_SIMD_CLONES
void accumulate_power_grouped(const cfloat* c, float* rd, std::size_t n, bool first) {
  accumulate_power_body<true>(c, rd, n, first);
}

void unpermute_groups(float* rd, std::size_t n) {
  for (std::size_t i = 0; i + 8 <= n; i += 8) {
    std::swap(rd[i + 2], rd[i + 4]);
    std::swap(rd[i + 3], rd[i + 5]);
  }
}

// out[i] = |c[i]|²·scale over `n` complex values.
LLM_SIMD_CLONES
void scaled_power(const cfloat* c, float* out, std::size_t n, float scale) {
  const float* f = reinterpret_cast<const float*>(c);
  const v8f vs = {scale, scale, scale, scale, scale, scale, scale, scale};
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) store8(out + i, power8<false>(f + 2 * i) * vs);
  for (; i < n; ++i) out[i] = norm2(c[i]) * scale;
}

// Σ_i x[i]·k[i] (no conjugation) over n complex samples, with the kernel given as its real and
// imaginary parts each duplicated per component (kr2 = kr0 kr0 kr1 kr1 ...): two products per
// component, no shuffles in the loop.
LLM_SIMD_CLONES
cfloat dot_kernel(const cfloat* xc, const float* kr2, const float* ki2, std::size_t n) {
  const float* x = reinterpret_cast<const float*>(xc);
  const std::size_t len = 2 * n;
  v8f a0 = {}, a1 = {}, b0 = {}, b1 = {};
  std::size_t i = 0;
  for (; i + 16 <= len; i += 16) {
    const v8f x0 = load8(x + i), x1 = load8(x + i + 8);
    a0 += x0 * load8(kr2 + i);
    a1 += x1 * load8(kr2 + i + 8);
    b0 += x0 * load8(ki2 + i);
    b1 += x1 * load8(ki2 + i + 8);
  }
  const v8f a = a0 + a1, b = b0 + b1;  // a = [xr·kr, xi·kr], b = [xr·ki, xi·ki] per sample
  float re = 0, im = 0;
  for (int j = 0; j < 8; j += 2) {
    re += a[j] - b[j + 1];
    im += a[j + 1] + b[j];
  }
  for (; i < len; i += 2) {
    re += x[i] * kr2[i] - x[i + 1] * ki2[i];
    im += x[i + 1] * kr2[i] + x[i] * ki2[i];
  }
  return {re, im};
}

// dot_kernel of four rows at once (rows x + r·stride, r = 0..3), sharing the kernel loads.
LLM_SIMD_CLONES
void dot_kernel4(const cfloat* xc, std::size_t stride, const float* kr2, const float* ki2, std::size_t n, cfloat* out) {
  const float* x = reinterpret_cast<const float*>(xc);
  const std::size_t len = 2 * n, st = 2 * stride;
  v8f a[4] = {}, b[4] = {};
  std::size_t i = 0;
  for (; i + 8 <= len; i += 8) {
    const v8f kr = load8(kr2 + i), ki = load8(ki2 + i);
    for (int r = 0; r < 4; ++r) {
      const v8f xv = load8(x + r * st + i);
      a[r] += xv * kr;
      b[r] += xv * ki;
    }
  }
  for (int r = 0; r < 4; ++r) {
    float re = 0, im = 0;
    for (int j = 0; j < 8; j += 2) {
      re += a[r][j] - b[r][j + 1];
      im += a[r][j + 1] + b[r][j];
    }
    const float* xr = x + r * st;
    for (std::size_t t = i; t < len; t += 2) {
      re += xr[t] * kr2[t] - xr[t + 1] * ki2[t];
      im += xr[t + 1] * kr2[t] + xr[t] * ki2[t];
    }
    out[r] = {re, im};
  }
}

// Σ_{m=1}^{n−1} (re[m]·cos(mθ) − im[m]·sin(mθ))·... with e^{jmθ} = (c1, s1)^m: eight independent
// phasor chains (two vectors of four, each advanced by e^{j8θ}), so the loop is throughput- rather
// than latency-bound. `re`, `im` hold n + 8 doubles (zero beyond n).
LLM_SIMD_CLONES
double trig_sum(const double* re, const double* im, int n, double c1, double s1) {
  double er[8], ei[8];
  er[0] = c1;
  ei[0] = s1;
  for (int j = 1; j < 8; ++j) {
    er[j] = er[j - 1] * c1 - ei[j - 1] * s1;
    ei[j] = er[j - 1] * s1 + ei[j - 1] * c1;
  }
  const double c8 = er[7], s8 = ei[7];
  v4d r0 = load4d(er), r1 = load4d(er + 4), i0 = load4d(ei), i1 = load4d(ei + 4);
  const v4d vc = {c8, c8, c8, c8}, vs = {s8, s8, s8, s8};
  v4d acc0 = {}, acc1 = {};
  for (int m = 1; m < n; m += 8) {
    acc0 += load4d(re + m) * r0 - load4d(im + m) * i0;
    acc1 += load4d(re + m + 4) * r1 - load4d(im + m + 4) * i1;
    const v4d t0 = r0 * vc - i0 * vs, t1 = r1 * vc - i1 * vs;
    i0 = r0 * vs + i0 * vc;
    i1 = r1 * vs + i1 * vc;
    r0 = t0;
    r1 = t1;
  }
  const v4d acc = acc0 + acc1;
  return (acc[0] + acc[1]) + (acc[2] + acc[3]);
}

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

std::string fmt(double v, int prec = 2) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(prec) << v;
  return os.str();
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
  background_model m;
  m.channels_ = bg.channels;
  m.samples_ = bg.samples;
  m.window_ = window;
  m.chirps_ = bg.frames * bg.loops;
  const int n = bg.samples;
  const auto w = make_window(window, n);
  std::vector<std::complex<double>> acc(static_cast<std::size_t>(bg.channels) * n);
  for (int f = 0; f < bg.frames; ++f) {
    for (int l = 0; l < bg.loops; ++l) {
      for (int v = 0; v < bg.channels; ++v) {
        const cfloat* x = &bg.at(f, l, v, 0);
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
  fft_buffer windowed, range, doppler, block, block2, ra_in, ra_out, det_in, det_out;
  int block_stride = 0;  // row stride of block2 (range spectra, loop × range), N + 4
  // Sub-bin range refinement: z_in = the RD cube's row at the target's Doppler bin / N, z_time
  // its IDFT, z_pad = z_time·e^{−jπn/N} (half_bin), z_pad_f its DFT (the odd bins of the 2N-point
  // DFT), ac_in/ac_out the channel-summed 2N-point power spectrum and its autocorrelation.
  fft_buffer z_in, z_time, z_pad, z_pad_f, ac_in, ac_out;
  std::vector<cfloat> half_bin;
  radar_config cfg;                             // for process_capture's layout check
  std::optional<capture_layout> checked_layout;  // the last layout validate_layout accepted
  fft_buffer row;                               // one decoded chirp (process_capture)
  std::vector<cfloat> staging;                  // a decoded frame (interleaved layouts only)
  fftwf_plan range_plan = nullptr, doppler_plan = nullptr, ra_plan = nullptr, det_plan = nullptr;
  fftwf_plan range_oop_plan = nullptr;  // windowed → range, for the Capon RA map
  fftwf_plan z_plan = nullptr, z_pad_plan = nullptr, ac_plan = nullptr;
  std::vector<std::uint8_t> keep_windowed;  // per channel: an azimuth channel (DoA, Capon RA map)
  // The zero-Doppler column of `doppler` (channel × range), copied while each channel's block is
  // still in L2: the RA map and a static target's sub-bin range read it contiguously.
  fft_buffer zd_col;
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
      const double ph = opt.tdm_compensation ? -two_pi * fd_hz * static_cast<double>(k) * chirp_period_s : 0.0;
      slot_comp[k] = cfloat(static_cast<float>(std::cos(ph)), static_cast<float>(std::sin(ph)));
    }
  }
  // e^{−j2π·kf·n/N}, by a double-precision recurrence (no sincos per sample).
  void fill_kernel(double kf) {
    const double rr = std::cos(-two_pi * kf / n), ri = std::sin(-two_pi * kf / n);
    double wr = 1.0, wi = 0.0;
    for (int i = 0; i < n; ++i) {
      const cfloat k(static_cast<float>(wr), static_cast<float>(wi));
      kernel_re2[2 * static_cast<std::size_t>(i)] = kernel_re2[2 * static_cast<std::size_t>(i) + 1] = k.real();
      kernel_im2[2 * static_cast<std::size_t>(i)] = kernel_im2[2 * static_cast<std::size_t>(i) + 1] = k.imag();
      const double t = wr * rr - wi * ri;
      wi = wr * ri + wi * rr;
      wr = t;
      if ((i & 63) == 63) {  // bound rounding drift
        const double a = -two_pi * kf * (i + 1) / n;
        wr = std::cos(a);
        wi = std::sin(a);
      }
    }
  }
  // Σ_v |DTFT of z_v at kf|² = Σ_m ρ[m]·e^{−j2π·kf·m/N} = ρ₀ + 2·Re Σ_{m≥1} ρ_m·e^{−j2π·kf·m/N}:
  // the RD power at (fractional range, this Doppler bin) from N lags instead of V·N samples.
  double dtft_power(double kf) const {
    const double ang = -two_pi * kf / n;
    return rho_re[0] + 2.0 * trig_sum(rho_re.data(), rho_im.data(), n, std::cos(ang), std::sin(ang));
  }
  double angle_of_u(double u) const { return std::asin(std::clamp(u, -1.0, 1.0)) * 180.0 / pi; }
  // Bartlett angle of one RD cell from the zero-padded FFT (parabolic interpolation in dB).
  bool cell_angle(int k, int d, double& angle_deg) {
    if (az.size() < 2 || ra_bins.empty()) return false;
    fill_slot_comp(d - zd);
    for (std::size_t i = 0; i < az.size(); ++i) {
      det_in[static_cast<std::size_t>(az_index[i])] =
          cmul(doppler[dop_index(az[i], k, d)], slot_comp[static_cast<std::size_t>(slot[static_cast<std::size_t>(az[i])])]);
    }
    fftwf_execute(det_plan);
    int best = 0;
    float best_p = -1;
    for (std::size_t c = 0; c < ra_bins.size(); ++c) {
      const float p = norm2(det_out[static_cast<std::size_t>(ra_bins[c])]);
      if (p > best_p) {
        best_p = p;
        best = static_cast<int>(c);
      }
    }
    double u = ra_u[static_cast<std::size_t>(best)];
    if (best > 0 && best + 1 < static_cast<int>(ra_bins.size())) {
      const double a = 10 * std::log10(norm2(det_out[static_cast<std::size_t>(ra_bins[best - 1])]) + 1e-30);
      const double b = 10 * std::log10(best_p + 1e-30);
      const double c = 10 * std::log10(norm2(det_out[static_cast<std::size_t>(ra_bins[best + 1])]) + 1e-30);
      const double den = a - 2 * b + c;
      if (den < 0) u += std::clamp(0.5 * (a - c) / den, -0.5, 0.5) * (ra_u[1] - ra_u[0]);
    }
    angle_deg = angle_of_u(u);
    return true;
  }
};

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

// Channel by channel, in one L2-resident work block: (range window, minus the background's mean
// windowed chirp) × (Doppler window with the fftshift modulation, a complex scalar per chirp) →
// range FFT → Doppler FFT (strided in, range × Doppler out) → accumulate the RD map. The range
// FFT is linear, so subtracting the background's spectrum and applying the Doppler window after
// it (the textbook order, numpy_chain.py's) equals doing both before it; this way one pass over
// the samples feeds both FFTs. `chirp(lp, ch)` gives the interleaved I/Q floats of one chirp of
// one channel. Layouts: windowed is channel × loop × sample, doppler is channel × range × Doppler.
template <class Chirp>
void frame_processor::impl_run(impl& s, Chirp&& chirp) {
  impl_run_fused(s, [&](int lp, int ch, const float* b, float* y, float* z, cfloat c) {
    return window_chirp(chirp(lp, ch), s.range_win2.data(), b, y, z, 2 * static_cast<std::size_t>(s.n), c.real(), c.imag());
  });
}

// `window(lp, ch, b, y, z, c)` windows one chirp (window_chirp's contract) and returns its peak.
template <class Window>
void frame_processor::impl_run_fused(impl& s, Window&& window) {
  const std::size_t nn = static_cast<std::size_t>(s.n), ll = static_cast<std::size_t>(s.l);
  const std::size_t blk = nn * ll;
  float peak = 0;
  for (int ch = 0; ch < s.v; ++ch) {
    cfloat* win = s.keep_windowed[static_cast<std::size_t>(ch)] ? s.windowed.data() + ch * blk : nullptr;
    cfloat* dop = s.doppler.data() + ch * blk;
    const float* b = reinterpret_cast<const float*>(s.bg_time.data() + ch * nn);
    for (int lp = 0; lp < s.l; ++lp) {
      peak = std::max(peak, window(lp, ch, b, win ? reinterpret_cast<float*>(win + lp * nn) : nullptr,
                                   reinterpret_cast<float*>(s.block.data() + lp * nn), s.dmod[static_cast<std::size_t>(lp)]));
    }
    fftwf_execute(s.range_plan);
    fftwf_execute_dft(s.doppler_plan, fc(s.block2.data()), fc(dop));
    accumulate_power_grouped(dop, s.rd.values.data(), blk, ch == 0);
    cfloat* zc = s.zd_col.data() + ch * nn;
    for (std::size_t k = 0; k < nn; ++k) zc[k] = dop[k * ll + static_cast<std::size_t>(s.zd)];
  }
  unpermute_groups(s.rd.values.data(), blk);
  s.range_valid = false;
  s.peak_adc = peak;
}

result<void> frame_processor::process(std::span<const cfloat> frame) {
  impl& s = *p_;
  const std::size_t cube = static_cast<std::size_t>(s.l) * s.v * s.n;
  if (frame.size() != cube) {
    return fail(error_kind::invalid_argument, "frame has " + std::to_string(frame.size()) + " samples, expected " +
                                                  std::to_string(s.l) + " loops x " + std::to_string(s.v) +
                                                  " channels x " + std::to_string(s.n) + " samples");
  }
  const std::size_t nn = static_cast<std::size_t>(s.n);
  const auto at = [&](int lp, int ch) { return frame.data() + (static_cast<std::size_t>(lp) * s.v + ch) * nn; };
  impl_run(s, [&](int lp, int ch) { return reinterpret_cast<const float*>(at(lp, ch)); });
  return detect_frame();
}

result<std::size_t> frame_processor::process_capture(std::span<const std::byte> bytes, const capture_layout& layout) {
  impl& s = *p_;
  if (!s.checked_layout || !(*s.checked_layout == layout)) {
    auto ok = validate_layout(s.cfg, layout);
    if (!ok) return tl::unexpected(ok.error());
    s.checked_layout = layout;
  }
  const std::size_t cube = static_cast<std::size_t>(s.l) * s.v * s.n;
  if (bytes.size() != 4 * cube) {
    return fail(error_kind::invalid_capture, (s.cfg.source.empty() ? std::string("<cfg>") : s.cfg.source) +
                                                 ": process_capture got " + std::to_string(bytes.size()) +
                                                 " bytes; one frame is " + std::to_string(4 * cube) + " bytes (" +
                                                 std::to_string(s.l) + " loops x " + std::to_string(s.v) +
                                                 " channels x " + std::to_string(s.n) + " samples x 4 bytes)");
  }
  const auto decode_row = detail::block_row_decoder_for(layout);
  if (!decode_row) {
    // Channel-interleaved: one RX's samples are spread over the chirp; decode the frame first.
    if (s.staging.size() != cube) s.staging.resize(cube);
    auto clipped = decode_frame(bytes, s.cfg, layout, s.staging);
    if (!clipped) return tl::unexpected(clipped.error());
    auto r = process(s.staging);
    if (!r) return tl::unexpected(r.error());
    return *clipped;
  }
  // Per-RX blocks: the chirp of (loop, channel) is the contiguous block at (loop·V + channel)·4N
  // bytes (formats.md §2: chirps in loop × slot order, RX blocks within). With AVX2 it is decoded
  // and windowed in one pass; otherwise decoded into a small L1-resident row (capture_codec's
  // decoder) and windowed from there. Both give the same bits.
  std::size_t clipped = 0;
  const std::size_t nn = static_cast<std::size_t>(s.n);
  const auto at = [&](int lp, int ch) { return bytes.data() + (static_cast<std::size_t>(lp) * s.v + ch) * 4 * nn; };
#if defined(LLM_X86)
  __m128i shuffle;
  if (cpu_has_avx2() && nn % 4 == 0 && block_shuffle(layout, shuffle)) {
    impl_run_fused(s, [&](int lp, int ch, const float* b, float* y, float* z, cfloat c) {
      bool rails = false;
      const float pk = window_block_avx2(at(lp, ch), nn, shuffle, s.range_win2.data(), b, y, z, c.real(), c.imag(), rails);
      if (rails) clipped += decode_row(at(lp, ch), s.row.data(), nn);  // the exact count (rare)
      return pk;
    });
    auto r = detect_frame();
    if (!r) return tl::unexpected(r.error());
    return clipped;
  }
#endif
  impl_run(s, [&](int lp, int ch) {
    clipped += decode_row(at(lp, ch), s.row.data(), nn);
    return reinterpret_cast<const float*>(s.row.data());
  });
  auto r = detect_frame();
  if (!r) return tl::unexpected(r.error());
  return clipped;
}

result<void> frame_processor::detect_frame() {
  impl& s = *p_;
  // 6. CFAR, and physical coordinates (with a quick FFT angle) for every grouped detection.
  auto found = s.cfar->detect(s.rd.values);
  if (!found) return tl::unexpected(found.error());
  s.dets.clear();
  for (const auto& c : *found) {
    detection dt;
    dt.range_bin = c.row;
    dt.doppler_bin = c.col;
    dt.range_m = c.row * s.range_bin_m;
    dt.velocity_mps = (c.col - s.zd) * s.velocity_bin_mps;
    dt.power = c.power;
    dt.threshold = c.threshold;
    dt.angle_valid = s.cell_angle(c.row, c.col, dt.angle_deg);
    if (s.dets.size() < s.dets.capacity()) s.dets.push_back(dt);
  }
  return {};
}

result<target_cell> frame_processor::select_target(const target_window& win, const target_hint* hint) const {
  const impl& s = *p_;
  int best = -1, best_static = -1;
  for (std::size_t i = 0; i < s.dets.size(); ++i) {
    const auto& d = s.dets[i];
    bool ok;
    if (hint) {
      ok = std::fabs(d.range_m - hint->range_m) <= hint->range_tolerance_m;
      if (ok && hint->angle_deg) ok = d.angle_valid && std::fabs(d.angle_deg - *hint->angle_deg) <= hint->angle_tolerance_deg;
    } else {
      ok = d.range_m >= win.min_range_m && d.range_m <= win.max_range_m;
      if (ok && d.angle_valid) ok = d.angle_deg >= win.min_angle_deg && d.angle_deg <= win.max_angle_deg;
    }
    if (!ok) continue;
    if (best < 0 || d.power > s.dets[static_cast<std::size_t>(best)].power) best = static_cast<int>(i);
    if (d.doppler_bin == s.zd && (best_static < 0 || d.power > s.dets[static_cast<std::size_t>(best_static)].power)) {
      best_static = static_cast<int>(i);
    }
  }
  const int pick = (win.prefer_static && best_static >= 0) ? best_static : best;
  if (pick >= 0) return target_cell{s.dets[static_cast<std::size_t>(pick)].range_bin, s.dets[static_cast<std::size_t>(pick)].doppler_bin};

  // Nothing: say what was searched and what the strongest cell there looked like.
  const double r0 = hint ? hint->range_m - hint->range_tolerance_m : win.min_range_m;
  const double r1 = hint ? hint->range_m + hint->range_tolerance_m : win.max_range_m;
  const int k0 = std::clamp(static_cast<int>(std::ceil(r0 / s.range_bin_m)), 0, s.n - 1);
  const int k1 = std::clamp(static_cast<int>(std::floor(r1 / s.range_bin_m)), 0, s.n - 1);
  int bk = k0, bd = s.zd;
  float bp = -1;
  for (int k = k0; k <= k1; ++k) {
    for (int d = 0; d < s.l; ++d) {
      if (s.rd(k, d) > bp) {
        bp = s.rd(k, d);
        bk = k;
        bd = d;
      }
    }
  }
  std::copy(s.rd.values.begin(), s.rd.values.end(), s.scratch.begin());
  auto mid = s.scratch.begin() + static_cast<std::ptrdiff_t>(s.scratch.size() / 2);
  std::nth_element(s.scratch.begin(), mid, s.scratch.end());
  const double median = std::max(static_cast<double>(*mid), 1e-30);
  std::string where;
  if (hint) {
    where = "near the hint " + fmt(hint->range_m) + " m +/- " + fmt(hint->range_tolerance_m) + " m";
    if (hint->angle_deg) where += ", " + fmt(*hint->angle_deg, 1) + " deg +/- " + fmt(hint->angle_tolerance_deg, 1) + " deg";
  } else {
    where = "in range " + fmt(win.min_range_m) + "-" + fmt(win.max_range_m) + " m, angle " + fmt(win.min_angle_deg, 1) +
            " to " + fmt(win.max_angle_deg, 1) + " deg";
  }
  std::string msg = "no CFAR detection " + where + " (" + std::to_string(s.dets.size()) + " detections elsewhere, Pfa " +
                    [&] { std::ostringstream os; os << s.opt.cfar.pfa; return os.str(); }() + ")";
  if (bp >= 0) {
    msg += "; strongest cell there: " + fmt(bk * s.range_bin_m) + " m, " + fmt((bd - s.zd) * s.velocity_bin_mps) +
           " m/s, " + fmt(10 * std::log10(std::max(static_cast<double>(bp), 1e-30) / median), 1) +
           " dB above the RD-map median (CFAR needs about " +
           fmt(10 * std::log10(s.cfar->threshold_factor(bk, bd) + 1e-30), 1) + " dB above its local mean)";
  }
  return fail(error_kind::no_target, msg);
}

frame_measurement frame_processor::measure(const target_cell& cell, const measure_options& mo) {
  impl& s = *p_;
  frame_measurement out;
  int k = std::clamp(cell.range_bin, 0, s.n - 1);
  int d = ((cell.doppler_bin % s.l) + s.l) % s.l;
  const auto wrap = [&](int dd) { return ((dd % s.l) + s.l) % s.l; };

  // Re-peak: the frame's maximum near the selected cell (a static target stays at zero Doppler).
  {
    const bool fixed_doppler = d == s.zd;
    const int k_base = k, d_base = d;
    float best = s.rd(k, d);
    for (int dk = -mo.search_range_bins; dk <= mo.search_range_bins; ++dk) {
      const int kk = k_base + dk;
      if (kk < 0 || kk >= s.n) continue;
      const int dspan = fixed_doppler ? 0 : std::min(mo.search_doppler_bins, (s.l - 1) / 2);
      for (int dd = -dspan; dd <= dspan; ++dd) {
        const int d2 = wrap(d_base + dd);
        if (s.rd(kk, d2) > best) {
          best = s.rd(kk, d2);
          k = kk;
          d = d2;
        }
      }
    }
  }
  out.range_bin = k;
  out.doppler_bin = d;

  // Doppler: parabolic interpolation in dB across the neighbouring Doppler bins; a target in the
  // zero-Doppler bin is static by definition of this processing (velocity 0).
  double m_bins = 0;
  if (d == s.zd) {
    out.is_static = true;
  } else if (s.l >= 3) {
    const double a = 10 * std::log10(s.rd(k, wrap(d - 1)) + 1e-30);
    const double b = 10 * std::log10(s.rd(k, d) + 1e-30);
    const double c = 10 * std::log10(s.rd(k, wrap(d + 1)) + 1e-30);
    const double den = a - 2 * b + c;
    m_bins = (d - s.zd) + (den < 0 ? std::clamp(0.5 * (a - c) / den, -0.5, 0.5) : 0.0);
  } else {
    m_bins = d - s.zd;
  }
  out.doppler_bin_frac = s.zd + m_bins;
  out.velocity_mps = m_bins * s.velocity_bin_mps;

  // The Doppler-filtered, background-subtracted, windowed chirp of each channel at this Doppler
  // bin, z_v = IDFT_N of its row of the RD cube (so its DTFT at an integer bin is exactly the RD
  // cell), then Σ_v of its autocorrelation (zero-padded to 2N: no circular wrap of the lags).
  const float inv_n = 1.0f / static_cast<float>(s.n);
  if (d == s.zd) {
    const std::size_t vn = static_cast<std::size_t>(s.v) * s.n;
    for (std::size_t i = 0; i < vn; ++i) s.z_in[i] = s.zd_col[i] * inv_n;
  } else {
    for (int ch = 0; ch < s.v; ++ch) {
      for (int i = 0; i < s.n; ++i) {
        s.z_in[static_cast<std::size_t>(ch) * s.n + i] = s.doppler[s.dop_index(ch, i, d)] * inv_n;
      }
    }
  }
  // Σ_v |DFT_2N(z_v zero-padded)|²: its even bins are Σ_v |X_v|², the RD map's column d itself;
  // its odd bins are Σ_v |DFT_N(z_v·e^{−jπn/N})|² (a half-bin shift), so one N-point transform per
  // channel gives them instead of a 2N-point one.
  fftwf_execute(s.z_plan);
  for (int ch = 0; ch < s.v; ++ch) {
    const cfloat* zt = s.z_time.data() + static_cast<std::size_t>(ch) * s.n;
    cfloat* zp = s.z_pad.data() + static_cast<std::size_t>(ch) * s.n;
    for (int i = 0; i < s.n; ++i) zp[i] = cmul(zt[i], s.half_bin[static_cast<std::size_t>(i)]);
  }
  fftwf_execute(s.z_pad_plan);
  const int n2 = 2 * s.n;
  {
    float* acc = s.ac_sum.data();
    for (int ch = 0; ch < s.v; ++ch) {
      accumulate_power(s.z_pad_f.data() + static_cast<std::size_t>(ch) * s.n, acc, static_cast<std::size_t>(s.n), ch == 0);
    }
    for (int f = 0; f < s.n; ++f) {
      s.ac_in[2 * static_cast<std::size_t>(f)] = cfloat(s.rd(f, d), 0.0f);
      s.ac_in[2 * static_cast<std::size_t>(f) + 1] = cfloat(acc[f], 0.0f);
    }
  }
  fftwf_execute(s.ac_plan);
  for (int lag = 0; lag < s.n; ++lag) {
    s.rho_re[static_cast<std::size_t>(lag)] = static_cast<double>(s.ac_out[static_cast<std::size_t>(lag)].real()) / n2;
    s.rho_im[static_cast<std::size_t>(lag)] = static_cast<double>(s.ac_out[static_cast<std::size_t>(lag)].imag()) / n2;
  }
  // Sub-bin range: the power is unimodal within ±1 bin of the integer peak (Hann main lobe ±2).
  double p_best = 0;
  const double kf = maximize_golden_section([&](double x) { return s.dtft_power(x); }, k - 1.0, k + 1.0,
                                            std::max(mo.range_tolerance_bins, 1e-7), &p_best);
  out.range_bin_frac = kf;
  out.range_m = kf * s.range_bin_m;
  out.peak_power = p_best;

  // Noise: mean of RD cells away from zero Doppler, from every above-threshold cell and from the
  // target, each with the CFAR guard region around it.
  const int gr = s.cfar->guard_rows(), gc = s.cfar->guard_cols();
  std::copy(s.base_mask.begin(), s.base_mask.end(), s.mask.begin());
  std::fill(s.row_excl.begin(), s.row_excl.end(), 0);
  const auto exclude = [&](int r, int c) {
    for (int rr = std::max(0, r - gr); rr <= std::min(s.n - 1, r + gr); ++rr) {
      s.row_excl[static_cast<std::size_t>(rr)] = 1;
      std::uint8_t* row = s.mask.data() + static_cast<std::size_t>(rr) * s.l;
      for (int dc = -gc; dc <= gc; ++dc) {
        int cc = c + dc;
        if (gc < s.l) {  // one wrap at most
          cc += cc < 0 ? s.l : 0;
          cc -= cc >= s.l ? s.l : 0;
        } else {
          cc = wrap(cc);
        }
        row[cc] = 0;
      }
    }
  };
  for (const auto& c : s.cfar->raw_detections()) exclude(c.row, c.col);
  exclude(k, d);
  // The median of the allowed cells, scaled to the Gamma(looks) mean: unlike the mean it ignores
  // the few rows a strong target leaks into below the CFAR threshold (residual Doppler spread
  // of a "static" object, phase noise), which otherwise raise the floor in proportion to the
  // target and compress high SNRs.
  int count = 0;
  {
    // Rows no exclusion touched have the base pattern (noise rows: the columns of base_runs), so
    // they are copied as runs; the others cell by cell, branch-free (their mask pattern defeats
    // branch prediction).
    const float* rd = s.rd.values.data();
    float* out = s.scratch.data();
    const std::uint8_t* mk = s.mask.data();
    std::size_t c = 0;
    const std::size_t ll = static_cast<std::size_t>(s.l);
    for (int r = s.noise_row0; r <= s.noise_row1; ++r) {
      const std::size_t base = static_cast<std::size_t>(r) * ll;
      if (!s.row_excl[static_cast<std::size_t>(r)]) {
        for (std::size_t j = 0; j + 1 < s.base_runs.size(); j += 2) {
          const std::size_t len = static_cast<std::size_t>(s.base_runs[j + 1] - s.base_runs[j]);
          std::copy_n(rd + base + static_cast<std::size_t>(s.base_runs[j]), len, out + c);
          c += len;
        }
      } else {
        for (std::size_t i = base; i < base + ll; ++i) {
          out[c] = rd[i];
          c += mk[i];
        }
      }
    }
    count = static_cast<int>(c);
  }
  if (count >= 64) {
    auto mid = s.scratch.begin() + count / 2;
    std::nth_element(s.scratch.begin(), mid, s.scratch.begin() + count);
    out.noise_power = *mid * s.median_to_mean;
    out.noise_cells = count;
  } else {
    // Few Doppler bins (e.g. one chirp per frame): zero-Doppler range cells away from every
    // detection, with a median (robust to the objects there) scaled to the Gamma(looks) mean.
    int nc = 0;
    for (int r = s.noise_row0; r <= s.noise_row1; ++r) {
      if (!s.row_excl[static_cast<std::size_t>(r)]) s.scratch[static_cast<std::size_t>(nc++)] = s.rd(r, s.zd);
    }
    if (nc == 0) {  // nothing left: the whole map's median, the least bad estimate
      std::copy(s.rd.values.begin(), s.rd.values.end(), s.scratch.begin());
      nc = static_cast<int>(s.rd.values.size());
    }
    auto mid = s.scratch.begin() + nc / 2;
    std::nth_element(s.scratch.begin(), mid, s.scratch.begin() + nc);
    out.noise_power = *mid * s.median_to_mean;
    out.noise_cells = nc;
    out.noise_fallback = true;
  }
  out.snr_linear = out.noise_power > 0 ? out.peak_power / out.noise_power : std::numeric_limits<double>::infinity();
  out.snr_db = 10 * std::log10(out.snr_linear);

  // Angle: one snapshot per loop at the fractional range bin (exact DTFT per azimuth channel),
  // background-subtracted and TDM-compensated with the target's Doppler.
  const std::size_t na = s.az.size();
  if (na >= 2) {
    s.fill_kernel(kf);
    s.fill_slot_comp(m_bins);
    const auto dot = [&](const cfloat* x) {  // Σ x·kernel (no conjugation)
      return dot_kernel(x, s.kernel_re2.data(), s.kernel_im2.data(), static_cast<std::size_t>(s.n));
    };
    for (std::size_t i = 0; i < na; ++i) {
      s.bg_k[i] = s.has_bg ? dot(s.bg_time.data() + static_cast<std::size_t>(s.az[i]) * s.n) : cfloat{};
    }
    for (std::size_t i = 0; i < na; ++i) {
      const int ch = s.az[i];
      const cfloat comp = s.slot_comp[static_cast<std::size_t>(s.slot[static_cast<std::size_t>(ch)])];
      const cfloat* rows = s.windowed.data() + static_cast<std::size_t>(ch) * s.l * s.n;
      int lp = 0;
      cfloat y4[4];
      for (; lp + 4 <= s.l; lp += 4) {
        dot_kernel4(rows + static_cast<std::size_t>(lp) * s.n, static_cast<std::size_t>(s.n), s.kernel_re2.data(),
                    s.kernel_im2.data(), static_cast<std::size_t>(s.n), y4);
        for (int r = 0; r < 4; ++r) s.snap[static_cast<std::size_t>(lp + r) * na + i] = cmul(y4[r] - s.bg_k[i], comp);
      }
      for (; lp < s.l; ++lp) {
        const cfloat y = dot(rows + static_cast<std::size_t>(lp) * s.n) - s.bg_k[i];
        s.snap[static_cast<std::size_t>(lp) * na + i] = cmul(y, comp);
      }
    }
    const Eigen::Map<const snapshot_matrix> y(s.snap.data(), static_cast<Eigen::Index>(na), s.l);
    array_matrix r;
    if (sample_covariance(y, true, r)) {
      auto capon = spatial_spectrum::create(s.az_array, r, doa_method::capon, s.opt.capon_loading);
      auto bart = spatial_spectrum::create(s.az_array, r, doa_method::bartlett, 0.0);
      if (capon && bart) {
        const auto& go = s.grid ? s.grid->options() : mo.doa;
        const bool use_grid = s.grid && go.min_angle_deg == mo.doa.min_angle_deg && go.max_angle_deg == mo.doa.max_angle_deg &&
                              go.grid_step_deg == mo.doa.grid_step_deg && go.tolerance_deg == mo.doa.tolerance_deg;
        const auto ec = use_grid ? estimate_doa(*capon, *s.grid) : estimate_doa(*capon, mo.doa);
        const auto eb = use_grid ? estimate_doa(*bart, *s.grid) : estimate_doa(*bart, mo.doa);
        out.angle_capon_deg = ec.angle_deg;
        out.angle_bartlett_deg = eb.angle_deg;
        const bool use_capon = mo.angle_method == doa_method::capon;
        out.angle_deg = use_capon ? ec.angle_deg : eb.angle_deg;
        out.angle_at_search_edge = use_capon ? ec.at_search_edge : eb.at_search_edge;
        out.angle_valid = true;
      }
    }
  }
  return out;
}

void frame_processor::compute_ra_map(std::optional<int> doppler_bin) {
  impl& s = *p_;
  const int d = doppler_bin ? ((*doppler_bin % s.l) + s.l) % s.l : s.zd;
  const std::size_t na = s.az.size();
  const int cols = s.ra.cols;
  if (na < 2 || s.ra_bins.empty()) {
    // No aperture: the single column is the channel-summed power at this Doppler bin.
    for (int k = 0; k < s.n; ++k) s.ra.values[static_cast<std::size_t>(k)] = s.rd(k, d);
    return;
  }
  s.fill_slot_comp(d - s.zd);
  if (!s.opt.capon_ra_map) {
    const float inv = 1.0f / static_cast<float>(na * na);
    for (std::size_t i = 0; i < na; ++i) {  // one strided stream per channel
      const int ch = s.az[i];
      const cfloat comp = s.slot_comp[static_cast<std::size_t>(s.slot[static_cast<std::size_t>(ch)])];
      // The zero-Doppler column is at hand contiguously; other bins are a strided read.
      const bool zero = d == s.zd;
      const cfloat* src = zero ? s.zd_col.data() + static_cast<std::size_t>(ch) * s.n : s.doppler.data() + s.dop_index(ch, 0, d);
      const std::size_t step = zero ? 1 : static_cast<std::size_t>(s.l);
      cfloat* dst = s.ra_in.data() + s.az_index[i];
      for (int k = 0; k < s.n; ++k) dst[static_cast<std::size_t>(k) * s.m] = cmul(src[static_cast<std::size_t>(k) * step], comp);
    }
    fftwf_execute(s.ra_plan);
    for (int k = 0; k < s.n; ++k) {
      const cfloat* row = s.ra_out.data() + static_cast<std::size_t>(k) * s.m;
      float* out = s.ra.values.data() + static_cast<std::size_t>(k) * cols;
      for (std::size_t j = 0; j + 1 < s.run_col.size(); ++j) {
        scaled_power(row + s.run_bin[j], out + s.run_col[j], static_cast<std::size_t>(s.run_col[j + 1] - s.run_col[j]), inv);
      }
    }
    return;
  }
  // Capon per range bin from the per-loop range spectra (background-subtracted, TDM-compensated),
  // computed here from the windowed chirps: process() itself does not need them.
  if (!s.range_valid) {
    const std::size_t blk = static_cast<std::size_t>(s.n) * s.l;
    for (int ch : s.az) fftwf_execute_dft(s.range_oop_plan, fc(s.windowed.data() + ch * blk), fc(s.range.data() + ch * blk));
    s.range_valid = true;
  }
  for (int k = 0; k < s.n; ++k) {
    for (int lp = 0; lp < s.l; ++lp) {
      for (std::size_t i = 0; i < na; ++i) {
        const int ch = s.az[i];
        cfloat y = s.range[(static_cast<std::size_t>(ch) * s.l + lp) * s.n + k];
        if (s.has_bg) y -= s.bg_spec[static_cast<std::size_t>(ch) * s.n + k];
        s.snap[static_cast<std::size_t>(lp) * na + i] = cmul(y, s.slot_comp[static_cast<std::size_t>(s.slot[static_cast<std::size_t>(ch)])]);
      }
    }
    const Eigen::Map<const snapshot_matrix> y(s.snap.data(), static_cast<Eigen::Index>(na), s.l);
    array_matrix r;
    float* out = s.ra.values.data() + static_cast<std::size_t>(k) * cols;
    auto spec = sample_covariance(y, true, r)
                    ? spatial_spectrum::create(s.az_array, r, doa_method::capon, s.opt.capon_loading)
                    : result<spatial_spectrum>(tl::unexpect, error{});
    for (int c = 0; c < cols; ++c) {
      out[c] = spec ? static_cast<float>(spec->power(s.angle_axis[static_cast<std::size_t>(c)])) : 0.0f;
    }
  }
}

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

bool frame_processor::angle_near_edge(double a, const target_window& w, double margin, double fov) {
  return a - w.min_angle_deg < margin || w.max_angle_deg - a < margin || std::fabs(a) > fov - margin;
}

}  // namespace llmaterial::dsp
