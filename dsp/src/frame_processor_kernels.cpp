// The hot loops of frame_processor (declared in frame_processor_impl.hpp): chirp windowing (and,
// with AVX2, its fusion with the int16 decode), power accumulation, the DTFT dot products of the
// angle snapshots and the trigonometric sum of the sub-bin range search.
#include "frame_processor_impl.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>

namespace llmaterial::dsp::detail {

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

}  // namespace llmaterial::dsp::detail
