#include "llmaterial/dsp/capture.hpp"
#include "llmaterial/dsp/frame_processor.hpp"  // detail::block_row_decoder_for
#include "llmaterial/dsp/frame_source.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <sstream>
#include <utility>

// Hot loops are compiled twice, an AVX2 body and the baseline (SSE2) default, chosen once at
// load time by the CPU (GCC target_clones). LLMATERIAL_SIMD_BASELINE_ONLY builds the default
// only (to check that both give the same results); so do non-x86 targets.
#if defined(LLMATERIAL_SIMD_BASELINE_ONLY) || !(defined(__x86_64__) || defined(__i386__))
#define LLM_SIMD_CLONES
#else
#define LLM_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#endif

namespace llmaterial::dsp {

namespace {

constexpr std::size_t record_header_bytes = 14;
// 1456 is what the DCA1000 sends; TI's DLL receive buffer is 1470/1472 bytes, so anything larger
// cannot have come from a DCA1000 record and means the file is not framed (or is corrupt).
constexpr std::uint32_t max_record_payload = 1472;
constexpr std::int16_t rail_low = std::numeric_limits<std::int16_t>::min();
constexpr std::int16_t rail_high = std::numeric_limits<std::int16_t>::max();

// Byte-wise little-endian loads: compilers turn these into plain loads on little-endian hosts and
// they stay correct (and alignment-free) elsewhere.
inline std::int16_t load_i16(const std::byte* p) noexcept {
  const auto u = static_cast<std::uint16_t>(std::to_integer<unsigned>(p[0]) |
                                            (std::to_integer<unsigned>(p[1]) << 8));
  return static_cast<std::int16_t>(u);
}

inline std::uint64_t load_le(const std::byte* p, int n) noexcept {
  std::uint64_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | std::to_integer<std::uint64_t>(p[i]);
  return v;
}

inline void store_i16(std::byte* p, std::int16_t v) noexcept {
  const auto u = static_cast<std::uint16_t>(v);
  p[0] = static_cast<std::byte>(u & 0xff);
  p[1] = static_cast<std::byte>(u >> 8);
}

inline std::size_t at_rail(std::int16_t v) noexcept {
  return static_cast<std::size_t>(v == rail_low) + static_cast<std::size_t>(v == rail_high);
}

// One complex sample from the two stream components A (first) and B (second).
template <bool QFirst>
inline cfloat make_sample(std::int16_t a, std::int16_t b) noexcept {
  if constexpr (QFirst) {
    return {static_cast<float>(b), static_cast<float>(a)};
  } else {
    return {static_cast<float>(a), static_cast<float>(b)};
  }
}

// ---- specialised frame decoders -------------------------------------------------------------
// Every decoder turns `chirps` consecutive chirps (2·N·R words each) into R×N samples per chirp,
// written in stream chirp order, which is exactly the cube's loop × (slot·R + rx) × sample order.
// Returns the number of components at the rails.
using frame_decoder = std::size_t (*)(const std::byte* in, cfloat* out, std::size_t chirps,
                                      int samples, int rx) noexcept;

// The per-RX block decoders run on GCC vector types, 8 samples (32 bytes in, 64 bytes out) per
// step, compiled twice (target_clones: AVX2 and the baseline SSE2, chosen once by the CPU at
// load time); the rail count is exact (a vector flag, and a scalar recount of the frame in the
// rare case that any component sits at a rail). Big-endian hosts use the scalar loops.
#pragma GCC diagnostic ignored "-Wpsabi"  // the 32-byte vector types never cross a call
typedef std::int16_t v16s __attribute__((vector_size(32)));
typedef std::int16_t v8s __attribute__((vector_size(16)));
typedef float v8f __attribute__((vector_size(32)));

// Scalar reference of the block decoders: Lanes = 1 is the de-laned A B pair layout.
template <int Lanes, bool QFirst>
std::size_t decode_blocks_scalar(const std::byte* in, cfloat* out, std::size_t first, std::size_t total) noexcept {
  std::size_t clipped = 0;
  for (std::size_t g = first; g < total; g += Lanes) {
    const std::byte* p = in + 4 * g;
    for (int j = 0; j < Lanes; ++j) {
      const std::int16_t a = load_i16(p + 2 * j);
      const std::int16_t b = load_i16(p + 2 * (Lanes + j));
      clipped += at_rail(a) + at_rail(b);
      out[g + j] = make_sample<QFirst>(a, b);
    }
  }
  return clipped;
}

// 16 words (8 samples) in stream order → I Q I Q ... (raw lanes: groups of Lanes words of A then
// Lanes of B; Lanes = 1: A B pairs).
template <int Lanes, bool QFirst>
inline v16s interleave_iq(const v16s& w) noexcept {
  if constexpr (Lanes == 1) {
    if constexpr (QFirst) return __builtin_shufflevector(w, w, 1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14);
    else return w;
  } else if constexpr (Lanes == 2) {
    if constexpr (QFirst) return __builtin_shufflevector(w, w, 2, 0, 3, 1, 6, 4, 7, 5, 10, 8, 11, 9, 14, 12, 15, 13);
    else return __builtin_shufflevector(w, w, 0, 2, 1, 3, 4, 6, 5, 7, 8, 10, 9, 11, 12, 14, 13, 15);
  } else {
    static_assert(Lanes == 4);
    if constexpr (QFirst) return __builtin_shufflevector(w, w, 4, 0, 5, 1, 6, 2, 7, 3, 12, 8, 13, 9, 14, 10, 15, 11);
    else return __builtin_shufflevector(w, w, 0, 4, 1, 5, 2, 6, 3, 7, 8, 12, 9, 13, 10, 14, 11, 15);
  }
}

template <int Lanes, bool QFirst>
LLM_SIMD_CLONES
std::size_t decode_blocks_vec(const std::byte* in, cfloat* out, std::size_t total) noexcept {
  float* o = reinterpret_cast<float*>(out);
  v16s rails = {};
  std::size_t i = 0;
  for (; i + 8 <= total; i += 8) {
    v16s w;
    std::memcpy(&w, in + 4 * i, sizeof w);
    rails |= (w == rail_low) | (w == rail_high);
    const v16s iq = interleave_iq<Lanes, QFirst>(w);
    const v8s lo = __builtin_shufflevector(iq, iq, 0, 1, 2, 3, 4, 5, 6, 7);
    const v8s hi = __builtin_shufflevector(iq, iq, 8, 9, 10, 11, 12, 13, 14, 15);
    const v8f flo = __builtin_convertvector(lo, v8f), fhi = __builtin_convertvector(hi, v8f);
    std::memcpy(o + 2 * i, &flo, sizeof flo);
    std::memcpy(o + 2 * i + 8, &fhi, sizeof fhi);
  }
  // The tail (total not a multiple of 8) and, only when a rail was seen, the exact count.
  std::size_t clipped = decode_blocks_scalar<(Lanes > 1 ? Lanes : 1), QFirst>(in, out, i, total);
  bool any = false;
  for (int j = 0; j < 16; ++j) any |= rails[j] != 0;
  if (any) {
    for (std::size_t k = 0; k < 2 * i; ++k) clipped += at_rail(load_i16(in + 2 * k));
  }
  return clipped;
}

// Per-RX blocks, raw lanes: groups of Lanes samples stored as Lanes words of A then Lanes of B.
// N is a multiple of Lanes, so groups never straddle an RX block and the whole frame is one flat
// run of groups whose sample order equals the output order.
template <int Lanes, bool QFirst>
std::size_t decode_blocks_raw(const std::byte* in, cfloat* out, std::size_t chirps, int samples,
                              int rx) noexcept {
  const std::size_t total = chirps * static_cast<std::size_t>(samples) * rx;
  if constexpr (std::endian::native == std::endian::little) {
    return decode_blocks_vec<Lanes, QFirst>(in, out, total);
  } else {
    return decode_blocks_scalar<Lanes, QFirst>(in, out, 0, total);
  }
}

// Per-RX blocks, de-laned: A B pairs, again one flat run in output order.
template <bool QFirst>
std::size_t decode_blocks_delaned(const std::byte* in, cfloat* out, std::size_t chirps,
                                  int samples, int rx) noexcept {
  const std::size_t total = chirps * static_cast<std::size_t>(samples) * rx;
  if constexpr (std::endian::native == std::endian::little) {
    return decode_blocks_vec<1, QFirst>(in, out, total);
  } else {
    return decode_blocks_scalar<1, QFirst>(in, out, 0, total);
  }
}

// Channel-interleaved, raw lanes: per time sample, RX in groups of Lanes (the last group may be
// short when R is not a multiple of Lanes), each group Lanes words of A then Lanes words of B.
// Rx is a template argument so the group arithmetic folds away.
template <int Lanes, int Rx, bool QFirst>
std::size_t decode_interleaved_raw(const std::byte* in, cfloat* out, std::size_t chirps,
                                   int samples, int /*rx*/) noexcept {
  std::size_t clipped = 0;
  for (std::size_t c = 0; c < chirps; ++c) {
    const std::byte* chirp_in = in + c * 4 * static_cast<std::size_t>(samples) * Rx;
    cfloat* chirp_out = out + c * static_cast<std::size_t>(samples) * Rx;
    for (int n = 0; n < samples; ++n) {
      const std::byte* p = chirp_in + 4 * static_cast<std::size_t>(n) * Rx;
      for (int g0 = 0; g0 < Rx; g0 += Lanes) {
        const int width = std::min(Lanes, Rx - g0);
        for (int j = 0; j < width; ++j) {
          const std::int16_t a = load_i16(p + 2 * (2 * g0 + j));
          const std::int16_t b = load_i16(p + 2 * (2 * g0 + width + j));
          clipped += at_rail(a) + at_rail(b);
          chirp_out[static_cast<std::size_t>(g0 + j) * samples + n] = make_sample<QFirst>(a, b);
        }
      }
    }
  }
  return clipped;
}

// Channel-interleaved, de-laned: per time sample A B pairs of RX0, RX1, ...
template <int Rx, bool QFirst>
std::size_t decode_interleaved_delaned(const std::byte* in, cfloat* out, std::size_t chirps,
                                       int samples, int /*rx*/) noexcept {
  std::size_t clipped = 0;
  for (std::size_t c = 0; c < chirps; ++c) {
    const std::byte* chirp_in = in + c * 4 * static_cast<std::size_t>(samples) * Rx;
    cfloat* chirp_out = out + c * static_cast<std::size_t>(samples) * Rx;
    for (int n = 0; n < samples; ++n) {
      const std::byte* p = chirp_in + 4 * static_cast<std::size_t>(n) * Rx;
      for (int r = 0; r < Rx; ++r) {
        const std::int16_t a = load_i16(p + 4 * r);
        const std::int16_t b = load_i16(p + 4 * r + 2);
        clipped += at_rail(a) + at_rail(b);
        chirp_out[static_cast<std::size_t>(r) * samples + n] = make_sample<QFirst>(a, b);
      }
    }
  }
  return clipped;
}

template <bool QFirst>
frame_decoder pick_interleaved(const capture_layout& layout, int rx) noexcept {
  if (layout.lanes == lane_layout::delaned) {
    switch (rx) {
      case 1: return &decode_interleaved_delaned<1, QFirst>;
      case 2: return &decode_interleaved_delaned<2, QFirst>;
      case 3: return &decode_interleaved_delaned<3, QFirst>;
      case 4: return &decode_interleaved_delaned<4, QFirst>;
      default: return nullptr;
    }
  }
  if (layout.num_lanes == 2) {
    switch (rx) {
      case 1: return &decode_interleaved_raw<2, 1, QFirst>;
      case 2: return &decode_interleaved_raw<2, 2, QFirst>;
      case 3: return &decode_interleaved_raw<2, 3, QFirst>;
      case 4: return &decode_interleaved_raw<2, 4, QFirst>;
      default: return nullptr;
    }
  }
  switch (rx) {
    case 1: return &decode_interleaved_raw<4, 1, QFirst>;
    case 2: return &decode_interleaved_raw<4, 2, QFirst>;
    case 3: return &decode_interleaved_raw<4, 3, QFirst>;
    case 4: return &decode_interleaved_raw<4, 4, QFirst>;
    default: return nullptr;
  }
}

template <bool QFirst>
frame_decoder pick_decoder(const capture_layout& layout, int rx) noexcept {
  if (layout.interleaved) return pick_interleaved<QFirst>(layout, rx);
  if (layout.lanes == lane_layout::delaned) return &decode_blocks_delaned<QFirst>;
  return layout.num_lanes == 2 ? &decode_blocks_raw<2, QFirst> : &decode_blocks_raw<4, QFirst>;
}

// ---- geometry and validation ----------------------------------------------------------------

struct frame_shape {
  int samples = 0;
  int rx = 0;
  int slots = 0;
  int loops = 0;
  std::size_t chirps_per_frame = 0;
  std::size_t bytes_per_chirp = 0;
  std::size_t bytes_per_frame = 0;
  frame_decoder decode = nullptr;
};

std::string source_prefix(const radar_config& cfg) {
  return (cfg.source.empty() ? std::string("<cfg>") : cfg.source) + ": ";
}

std::string dimensions_text(const frame_shape& s) {
  std::ostringstream os;
  os << s.bytes_per_frame << " bytes per frame (" << s.samples << " complex samples × " << s.rx
     << " RX × 4 bytes = " << s.bytes_per_chirp << " bytes per chirp, × " << s.slots
     << " chirps per loop × " << s.loops << " loops)";
  return os.str();
}

result<frame_shape> make_shape(const radar_config& cfg, const capture_layout& layout) {
  // The message prefix is only built on an error path: decode_frame calls this per frame and
  // must not allocate.
  const auto where = [&cfg] { return source_prefix(cfg); };
  if (!cfg.derived.complex_samples) {
    if (cfg.adcbuf_real != 0) {
      return fail(error_kind::invalid_capture,
                  where() + "adcbufCfg selects real ADC samples (adcOutputFmt 1); only complex "
                          "captures are decoded: set the second adcbufCfg value to 0, e.g. "
                          "`adcbufCfg -1 0 1 1 1`, and record again");
    }
    return fail(error_kind::invalid_capture,
                where() + "adcCfg selects real ADC samples (adcOutputFmt 0); only complex captures "
                        "are decoded: use `adcCfg 2 1` (16-bit, complex 1x) and record again");
  }
  if (cfg.lvds_header) {
    return fail(error_kind::invalid_capture,
                where() + "lvdsStreamCfg enables the HSI header, whose per-chirp headers are not "
                        "decoded: record with the header off, `lvdsStreamCfg -1 0 1 0`");
  }
  frame_shape s;
  s.samples = cfg.derived.num_samples;
  s.rx = cfg.derived.num_rx;
  s.slots = cfg.derived.num_slots;
  s.loops = cfg.derived.num_loops;
  if (s.samples <= 0 || s.rx <= 0 || s.slots <= 0 || s.loops <= 0) {
    std::ostringstream os;
    os << where() << "the config has no complete frame geometry (" << s.samples << " samples, "
       << s.rx << " RX, " << s.slots << " chirps per loop, " << s.loops
       << " loops): check profileCfg, channelCfg and frameCfg";
    return fail(error_kind::invalid_config, os.str());
  }
  if (cfg.derived.num_virtual != s.slots * s.rx) {
    std::ostringstream os;
    os << where() << "inconsistent config: " << cfg.derived.num_virtual
       << " virtual channels for " << s.slots << " chirps per loop × " << s.rx << " RX";
    return fail(error_kind::internal, os.str());
  }
  if (s.rx > 4) {
    std::ostringstream os;
    os << where() << s.rx << " RX enabled; the devices have at most 4 (channelCfg rxChannelEn)";
    return fail(error_kind::invalid_capture, os.str());
  }
  if (layout.num_lanes != 2 && layout.num_lanes != 4) {
    std::ostringstream os;
    os << layout.num_lanes << " LVDS lanes requested; the DCA1000 layouts use 2 or 4 lanes";
    return fail(error_kind::invalid_argument, os.str());
  }
  if (!layout.interleaved) {
    if (s.rx == 3) {
      return fail(error_kind::invalid_capture,
                  where() + "3 RX enabled with per-RX blocks (non-interleaved); 3 RX only exists "
                          "channel-interleaved (xWR14xx): enable 1, 2 or 4 RX in channelCfg, or, "
                          "for an xWR14xx capture, decode it interleaved (adcbufCfg "
                          "ChanInterleave 0)");
    }
    if (layout.lanes == lane_layout::raw && s.samples % layout.num_lanes != 0) {
      std::ostringstream os;
      os << where() << s.samples << " ADC samples per chirp cannot be streamed on "
         << layout.num_lanes << " lanes without interleave (the lane groups hold "
         << layout.num_lanes << " samples each): use a multiple of " << layout.num_lanes
         << " for numAdcSamples in profileCfg";
      return fail(error_kind::invalid_capture, os.str());
    }
  }
  s.chirps_per_frame = static_cast<std::size_t>(s.slots) * s.loops;
  s.bytes_per_chirp = 4 * static_cast<std::size_t>(s.samples) * s.rx;
  s.bytes_per_frame = s.bytes_per_chirp * s.chirps_per_frame;
  if ((cfg.derived.bytes_per_chirp != 0 && cfg.derived.bytes_per_chirp != s.bytes_per_chirp) ||
      (cfg.derived.bytes_per_frame != 0 && cfg.derived.bytes_per_frame != s.bytes_per_frame)) {
    std::ostringstream os;
    os << where() << "the config's byte sizes (" << cfg.derived.bytes_per_chirp
       << " per chirp, " << cfg.derived.bytes_per_frame << " per frame) disagree with the "
       << "header-less complex layout, " << dimensions_text(s);
    return fail(error_kind::internal, os.str());
  }
  s.decode = layout.iq == iq_order::q_first ? pick_decoder<true>(layout, s.rx)
                                            : pick_decoder<false>(layout, s.rx);
  if (s.decode == nullptr) return fail(error_kind::internal, where() + "no decoder for the layout");
  return s;
}

// Reference position of one component inside a chirp, in words: the formats.md §2.6 formulas,
// generalised to L lanes. The encoder uses it directly (it is slow but obviously right); the
// decoders above are its fast inverses and the round-trip tests hold them to it.
std::size_t word_in_chirp(const capture_layout& layout, int samples, int rx, int r, int n, int q) {
  const auto N = static_cast<std::size_t>(samples);
  const auto R = static_cast<std::size_t>(rx);
  const auto L = static_cast<std::size_t>(layout.num_lanes);
  if (!layout.interleaved) {
    const std::size_t base = static_cast<std::size_t>(r) * 2 * N;
    if (layout.lanes == lane_layout::delaned) return base + 2 * n + q;
    return base + (n / L) * 2 * L + q * L + n % L;
  }
  const std::size_t base = static_cast<std::size_t>(n) * 2 * R;
  if (layout.lanes == lane_layout::delaned) return base + 2 * r + q;
  const std::size_t g0 = (r / L) * L;
  const std::size_t width = std::min(L, R - g0);
  return base + 2 * g0 + q * width + (r - g0);
}

inline std::int16_t saturate(float x, std::size_t& clipped) noexcept {
  // NaN carries no value; writing 0 keeps the stream decodable.
  if (std::isnan(x)) return 0;
  const float r = std::nearbyint(x);
  const float clamped = std::clamp(r, static_cast<float>(rail_low), static_cast<float>(rail_high));
  const auto v = static_cast<std::int16_t>(clamped);
  clipped += at_rail(v);
  return v;
}


// ---- spectral self-check ------------------------------------------------------------------

// A small in-house FFT: detect_layout is the only user here, and FFTW's planner is not
// thread-safe, so planning from a job thread could race with other modules' plans.
class spectrum_engine {
 public:
  explicit spectrum_engine(int n) : n_(n), pow2_(n > 0 && (n & (n - 1)) == 0), window_(n) {
    for (int i = 0; i < n; ++i) {
      window_[i] = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * i / n);  // periodic Hann
    }
    twiddle_.resize(pow2_ ? n / 2 : n);
    for (std::size_t k = 0; k < twiddle_.size(); ++k) {
      twiddle_[k] = std::polar(1.0, -2.0 * std::numbers::pi * static_cast<double>(k) / n);
    }
    if (pow2_) {
      reversed_.resize(n);
      int bits = 0;
      while ((1 << bits) < n) ++bits;
      for (int i = 0; i < n; ++i) {
        int r = 0;
        for (int b = 0; b < bits; ++b) r |= ((i >> b) & 1) << (bits - 1 - b);
        reversed_[i] = r;
      }
    }
    work_.resize(n);
    out_.resize(n);
  }

  /// Power spectrum of one chirp after removing its mean and applying the window.
  const std::vector<double>& power(const cfloat* x) {
    std::complex<double> mean = 0;
    for (int i = 0; i < n_; ++i) mean += std::complex<double>(x[i]);
    mean /= static_cast<double>(n_);
    for (int i = 0; i < n_; ++i) work_[i] = (std::complex<double>(x[i]) - mean) * window_[i];
    pow2_ ? fft() : dft();
    power_.resize(n_);
    for (int i = 0; i < n_; ++i) power_[i] = std::norm(out_[i]);
    return power_;
  }

 private:
  void fft() {
    for (int i = 0; i < n_; ++i) out_[reversed_[i]] = work_[i];
    for (int len = 2; len <= n_; len <<= 1) {
      const int step = n_ / len;
      for (int start = 0; start < n_; start += len) {
        for (int j = 0; j < len / 2; ++j) {
          const auto t = twiddle_[j * step] * out_[start + j + len / 2];
          const auto u = out_[start + j];
          out_[start + j] = u + t;
          out_[start + j + len / 2] = u - t;
        }
      }
    }
  }
  void dft() {
    for (int k = 0; k < n_; ++k) {
      std::complex<double> acc = 0;
      for (int i = 0; i < n_; ++i) acc += work_[i] * twiddle_[(static_cast<std::size_t>(k) * i) % n_];
      out_[k] = acc;
    }
  }

  int n_;
  bool pow2_;
  std::vector<double> window_;
  std::vector<std::complex<double>> twiddle_;
  std::vector<int> reversed_;
  std::vector<std::complex<double>> work_, out_;
  std::vector<double> power_;
};

struct spectral_figures {
  double image_rejection_db = 0;
  double peakiness_db = 0;
  std::size_t spectra = 0;
};

// Image rejection over all analysed chirps and channels (ratio of summed energies, so strong
// chirps dominate, as they would for a user looking at the range profile) and the mean
// peak-to-median ratio of the individual spectra.
spectral_figures measure_spectra(std::span<const cfloat> samples, int n, std::size_t max_spectra) {
  spectral_figures fig;
  if (n < 4) return fig;
  spectrum_engine engine(n);
  std::vector<double> sorted(static_cast<std::size_t>(n) - 1);
  double positive = 0, negative = 0, peak_sum = 0;
  const std::size_t count = std::min(samples.size() / n, max_spectra);
  for (std::size_t c = 0; c < count; ++c) {
    const auto& p = engine.power(samples.data() + c * n);
    for (int k = 1; k < n / 2; ++k) positive += p[k];
    for (int k = n / 2 + 1; k < n; ++k) negative += p[k];
    std::copy(p.begin() + 1, p.end(), sorted.begin());
    const auto mid = sorted.begin() + sorted.size() / 2;
    std::nth_element(sorted.begin(), mid, sorted.end());
    const double median = *mid;
    const double peak = *std::max_element(p.begin() + 1, p.end());
    if (median > 0 && peak > 0) {  // zero-filled or constant chirps carry no evidence
      peak_sum += 10.0 * std::log10(peak / median);
      ++fig.spectra;
    }
  }
  // The floor keeps an all-zero capture at 0 dB instead of NaN.
  constexpr double floor = 1e-30;
  fig.image_rejection_db = 10.0 * std::log10((positive + floor) / (negative + floor));
  fig.peakiness_db = fig.spectra > 0 ? peak_sum / static_cast<double>(fig.spectra) : 0.0;
  return fig;
}

// Two layouts are the same hypothesis when they put every component at the same word (e.g.
// de-laned interleaved on 2 or 4 lanes, or any interleave with one RX).
std::vector<std::size_t> chirp_word_map(const capture_layout& layout, int samples, int rx) {
  std::vector<std::size_t> map;
  map.reserve(static_cast<std::size_t>(samples) * rx * 2);
  for (int r = 0; r < rx; ++r) {
    for (int n = 0; n < samples; ++n) {
      const int a = layout.iq == iq_order::i_first ? 0 : 1;
      map.push_back(word_in_chirp(layout, samples, rx, r, n, a));      // I
      map.push_back(word_in_chirp(layout, samples, rx, r, n, 1 - a));  // Q
    }
  }
  return map;
}

// Resolves framing and the size checks shared by decode_capture and detect_layout.
struct stream_view {
  std::vector<std::byte> storage;  // holds the unframed stream when framing was removed
  std::span<const std::byte> bytes;
  std::size_t frames = 0;
};

result<std::size_t> describe_shape(std::size_t stream_bytes, const radar_config& cfg, const frame_shape& shape,
                                   decode_report& report) {
  report.bytes_in = stream_bytes;
  const std::size_t frames = stream_bytes / shape.bytes_per_frame;
  const std::size_t remainder = stream_bytes % shape.bytes_per_frame;
  const std::string where = source_prefix(cfg);
  if (stream_bytes == 0) {
    return fail(error_kind::invalid_capture,
                where + "the capture is empty (0 bytes), while the config implies " +
                    dimensions_text(shape) + ": check that the recording ran and that this is "
                                             "the right file");
  }
  if (frames == 0) {
    std::ostringstream os;
    os << where << "the capture holds " << stream_bytes
       << " bytes, less than one frame: the config implies " << dimensions_text(shape)
       << "; check that this .cfg is the one the capture was recorded with";
    return fail(error_kind::invalid_capture, os.str());
  }
  if (remainder != 0) {
    report.dropped_bytes = remainder;
    report.dropped_chirps = remainder / shape.bytes_per_chirp;
    const std::size_t into_chirp = remainder % shape.bytes_per_chirp;
    report.truncated_chirp = into_chirp != 0;
    std::ostringstream os;
    if (report.truncated_chirp) {
      os << "capture ends " << into_chirp << " bytes into chirp " << report.dropped_chirps
         << " of frame " << frames << " (" << shape.bytes_per_frame - remainder
         << " bytes short of a whole frame): the partial frame (" << report.dropped_chirps
         << " complete chirps, " << remainder << " bytes) was dropped";
    } else {
      os << "capture ends after chirp " << report.dropped_chirps - 1 << " of frame "
         << frames << " (" << shape.bytes_per_frame - remainder
         << " bytes short of a whole frame): the partial frame (" << report.dropped_chirps
         << " complete chirps, " << remainder << " bytes) was dropped";
    }
    report.warnings.push_back(os.str());
  }
  report.frames = frames;
  return frames;
}

result<stream_view> open_stream(std::span<const std::byte> bytes, const radar_config& cfg,
                                const frame_shape& shape, decode_report& report) {
  stream_view view;
  view.bytes = bytes;
  if (looks_framed(bytes)) {
    auto unframed = unframe_records(bytes);
    if (!unframed) return tl::unexpected(unframed.error());
    report_framing(*unframed, report);
    view.storage = std::move(unframed->bytes);
    view.bytes = view.storage;
  }
  auto frames = describe_shape(view.bytes.size(), cfg, shape, report);
  if (!frames) return tl::unexpected(frames.error());
  view.frames = *frames;
  return view;
}

}  // namespace

capture_layout default_layout(const radar_config& cfg) {
  capture_layout layout;
  layout.lanes = lane_layout::raw;
  layout.iq = cfg.q_first ? iq_order::q_first : iq_order::i_first;
  layout.num_lanes = 2;
  layout.interleaved = cfg.interleaved;
  return layout;
}

std::string to_string(const capture_layout& layout) {
  std::string s = layout.lanes == lane_layout::raw ? "raw" : "delaned";
  s += layout.iq == iq_order::i_first ? "/i-first/" : "/q-first/";
  s += std::to_string(layout.num_lanes) + "-lane/";
  s += layout.interleaved ? "interleaved" : "blocks";
  return s;
}

result<void> validate_layout(const radar_config& cfg, const capture_layout& layout) {
  auto shape = make_shape(cfg, layout);
  if (!shape) return tl::unexpected(shape.error());
  return {};
}

result<std::size_t> describe_stream(std::size_t stream_bytes, const radar_config& cfg, const capture_layout& layout,
                                    decode_report& report) {
  auto shape = make_shape(cfg, layout);
  if (!shape) return tl::unexpected(shape.error());
  report.layout = layout;
  return describe_shape(stream_bytes, cfg, *shape, report);
}

void report_framing(const unframed_stream& unframed, decode_report& report) {
  report.framed_records = true;
  report.packets = unframed.packets;
  report.lost_bytes = unframed.lost_bytes;
  if (unframed.lost_bytes > 0 || unframed.out_of_order > 0) {
    std::ostringstream os;
    os << "the framed records missed " << unframed.lost_bytes << " bytes (lost packets), "
       << "zero-filled in place";
    if (unframed.out_of_order > 0) {
      os << "; " << unframed.out_of_order << " records arrived out of order and were placed "
         << "by their byte_count";
    }
    report.warnings.push_back(os.str());
  }
}

bool looks_framed(std::span<const std::byte> bytes) noexcept {
  if (bytes.size() < record_header_bytes) return false;
  const auto seq = load_le(bytes.data(), 4);
  const auto size = load_le(bytes.data() + 4, 4);
  const auto byte_count = load_le(bytes.data() + 8, 6);
  return seq == 1 && size >= 1 && size <= max_record_payload && byte_count == 0;
}

result<unframed_stream> unframe_records(std::span<const std::byte> bytes) {
  struct record {
    std::uint64_t at;    // stream offset of the payload
    std::size_t from;    // offset of the payload in `bytes`
    std::uint32_t size;
  };
  std::vector<record> records;
  unframed_stream out;
  std::uint64_t stream_end = 0, payload_total = 0, max_seq = 0;
  std::size_t furthest_record = 0;
  std::size_t off = 0;
  while (off < bytes.size()) {
    const std::size_t left = bytes.size() - off;
    if (left < record_header_bytes) {
      std::ostringstream os;
      os << "framed records: " << left << " trailing bytes at byte offset " << off
         << " are too short for a 14-byte record header; the file is truncated or not framed";
      return fail(error_kind::invalid_capture, os.str());
    }
    const std::byte* h = bytes.data() + off;
    const auto seq = load_le(h, 4);
    const auto size = static_cast<std::uint32_t>(load_le(h + 4, 4));
    const auto byte_count = load_le(h + 8, 6);
    if (size == 0 || size > max_record_payload) {
      std::ostringstream os;
      os << "framed records: the record at byte offset " << off << " (seq " << seq
         << ") declares a payload of " << size << " bytes, outside 1.." << max_record_payload
         << "; the file is corrupt there, or it is not framed records";
      return fail(error_kind::invalid_capture, os.str());
    }
    if (size > left - record_header_bytes) {
      std::ostringstream os;
      os << "framed records: the record at byte offset " << off << " (seq " << seq
         << ") declares " << size << " payload bytes but only " << left - record_header_bytes
         << " follow its header; the file is truncated";
      return fail(error_kind::invalid_capture, os.str());
    }
    if (!records.empty() && seq <= max_seq) ++out.out_of_order;
    max_seq = std::max(max_seq, seq);
    records.push_back({byte_count, off + record_header_bytes, size});
    payload_total += size;
    if (byte_count + size > stream_end) {
      stream_end = byte_count + size;
      furthest_record = off;
    }
    off += record_header_bytes + size;
  }
  // A byte_count far beyond what all records carry would make us allocate and zero-fill a huge
  // stream from one corrupt field (a 63 MB file once asked for 2.95 GB). The stream may hold at
  // most as many zero-filled bytes as the records carry, plus 64 KiB for short captures: memory
  // stays within twice the file, and no capture worth decoding lost more than half its packets.
  constexpr std::uint64_t slack_bytes = 64 * 1024;
  if (stream_end > 2 * payload_total + slack_bytes) {
    std::ostringstream os;
    os << "framed records: the record at byte offset " << furthest_record
       << " places its payload at stream offset " << stream_end
       << ", but all records together carry only " << payload_total
       << " bytes; its byte_count is corrupt (the stream is bounded to twice the payload carried, "
       << "plus " << slack_bytes << " bytes, rather than zero-filling the difference)";
    return fail(error_kind::invalid_capture, os.str());
  }
  out.packets = records.size();
  out.bytes.assign(static_cast<std::size_t>(stream_end), std::byte{0});
  for (const auto& r : records) {
    std::memcpy(out.bytes.data() + r.at, bytes.data() + r.from, r.size);
  }
  // Coverage from merged intervals, so duplicated or overlapping records are not counted twice.
  std::sort(records.begin(), records.end(),
            [](const record& a, const record& b) { return a.at < b.at; });
  std::uint64_t covered = 0, reach = 0;
  for (const auto& r : records) {
    const std::uint64_t end = r.at + r.size;
    if (end > reach) {
      covered += end - std::max(reach, r.at);
      reach = end;
    }
  }
  out.lost_bytes = static_cast<std::size_t>(stream_end - covered);
  return out;
}

result<std::size_t> decode_frame(std::span<const std::byte> frame_bytes, const radar_config& cfg,
                                 const capture_layout& layout, std::span<cfloat> out) {
  auto shape = make_shape(cfg, layout);
  if (!shape) return tl::unexpected(shape.error());
  const std::size_t samples_per_frame =
      shape->chirps_per_frame * static_cast<std::size_t>(shape->samples) * shape->rx;
  if (frame_bytes.size() != shape->bytes_per_frame || out.size() != samples_per_frame) {
    std::ostringstream os;
    os << source_prefix(cfg) << "decode_frame got " << frame_bytes.size() << " bytes and room for "
       << out.size() << " samples; one frame is " << dimensions_text(*shape) << " and "
       << samples_per_frame << " samples";
    return fail(error_kind::invalid_capture, os.str());
  }
  return shape->decode(frame_bytes.data(), out.data(), shape->chirps_per_frame, shape->samples,
                       shape->rx);
}

namespace detail {

namespace {
template <int Lanes, bool QFirst>
std::size_t decode_block_row(const std::byte* in, cfloat* out, std::size_t samples) noexcept {
  if constexpr (Lanes == 1) {
    return decode_blocks_delaned<QFirst>(in, out, 1, static_cast<int>(samples), 1);
  } else {
    return decode_blocks_raw<Lanes, QFirst>(in, out, 1, static_cast<int>(samples), 1);
  }
}
}  // namespace

block_row_decoder block_row_decoder_for(const capture_layout& layout) noexcept {
  if (layout.interleaved) return nullptr;
  const bool q = layout.iq == iq_order::q_first;
  if (layout.lanes == lane_layout::delaned) return q ? &decode_block_row<1, true> : &decode_block_row<1, false>;
  if (layout.num_lanes == 2) return q ? &decode_block_row<2, true> : &decode_block_row<2, false>;
  if (layout.num_lanes == 4) return q ? &decode_block_row<4, true> : &decode_block_row<4, false>;
  return nullptr;
}

}  // namespace detail

result<decoded_capture> decode_capture(std::span<const std::byte> bytes, const radar_config& cfg,
                                       const capture_layout& layout) {
  auto shape = make_shape(cfg, layout);
  if (!shape) return tl::unexpected(shape.error());
  decoded_capture result;
  result.report.layout = layout;
  auto view = open_stream(bytes, cfg, *shape, result.report);
  if (!view) return tl::unexpected(view.error());

  result.cube = radar_cube(static_cast<int>(view->frames), shape->loops, shape->slots * shape->rx,
                           shape->samples);
  std::size_t clipped = 0;
  for (std::size_t f = 0; f < view->frames; ++f) {
    clipped += shape->decode(view->bytes.data() + f * shape->bytes_per_frame,
                             result.cube.frame(static_cast<int>(f)).data(),
                             shape->chirps_per_frame, shape->samples, shape->rx);
  }
  result.report.frames = view->frames;
  result.report.clipped_samples = clipped;
  result.report.total_components = 2 * result.cube.data.size();
  return result;
}

std::vector<std::byte> encode_capture(const radar_cube& cube, const radar_config& cfg,
                                      const capture_layout& layout, std::size_t* clipped) {
  if (clipped != nullptr) *clipped = 0;
  auto shape = make_shape(cfg, layout);
  if (!shape || cube.loops != shape->loops || cube.channels != shape->slots * shape->rx ||
      cube.samples != shape->samples || cube.frames < 0 ||
      cube.data.size() != cube.frame_size() * static_cast<std::size_t>(cube.frames)) {
    return {};
  }
  const int R = shape->rx;
  std::vector<std::size_t> map;  // words of (r, n, q) inside a chirp, computed once
  map.reserve(static_cast<std::size_t>(shape->samples) * R * 2);
  for (int r = 0; r < R; ++r) {
    for (int n = 0; n < shape->samples; ++n) {
      for (int q = 0; q < 2; ++q) map.push_back(word_in_chirp(layout, shape->samples, R, r, n, q));
    }
  }
  const bool q_first = layout.iq == iq_order::q_first;
  std::vector<std::byte> bytes(shape->bytes_per_frame * static_cast<std::size_t>(cube.frames));
  std::size_t rails = 0;
  const std::size_t chirps = shape->chirps_per_frame * static_cast<std::size_t>(cube.frames);
  for (std::size_t c = 0; c < chirps; ++c) {
    const cfloat* in = cube.data.data() + c * static_cast<std::size_t>(R) * shape->samples;
    std::byte* chirp = bytes.data() + c * shape->bytes_per_chirp;
    std::size_t m = 0;
    for (int i = 0; i < R * shape->samples; ++i) {
      const std::int16_t re = saturate(in[i].real(), rails);
      const std::int16_t im = saturate(in[i].imag(), rails);
      store_i16(chirp + 2 * map[m++], q_first ? im : re);  // component q = 0 is A, first
      store_i16(chirp + 2 * map[m++], q_first ? re : im);
    }
  }
  if (clipped != nullptr) *clipped = rails;
  return bytes;
}

result<layout_detection> detect_layout(std::span<const std::byte> bytes, const radar_config& cfg) {
  // Framing, empty and short streams are judged once, with the config's own layout: they do not
  // depend on the lane hypothesis.
  const capture_layout base = default_layout(cfg);
  capture_layout probe = base;
  probe.interleaved = true;  // accepted for every RX count and N, so only real problems remain
  auto shape = make_shape(cfg, probe);
  if (!shape) return tl::unexpected(shape.error());
  decode_report report;
  auto view = open_stream(bytes, cfg, *shape, report);
  if (!view) return tl::unexpected(view.error());

  constexpr std::size_t max_frames = 4;
  const std::size_t frames = std::min(view->frames, max_frames);
  const auto analysed = view->bytes.first(frames * shape->bytes_per_frame);
  // Bound the work for odd N, where the spectra fall back to a direct DFT.
  const bool pow2 = (shape->samples & (shape->samples - 1)) == 0;
  const std::size_t max_spectra = pow2 ? std::numeric_limits<std::size_t>::max() : 512;

  std::vector<capture_layout> candidates;
  for (lane_layout lanes : {lane_layout::raw, lane_layout::delaned}) {
    for (auto [num_lanes, interleaved] : {std::pair{2, false}, {2, true}, {4, true}}) {
      for (iq_order iq : {iq_order::i_first, iq_order::q_first}) {
        candidates.push_back({lanes, iq, num_lanes, interleaved});
      }
    }
  }
  layout_detection detection;
  std::vector<std::vector<std::size_t>> seen_maps;
  std::vector<cfloat> samples(frames * shape->chirps_per_frame * shape->rx * shape->samples);
  for (const auto& layout : candidates) {
    auto s = make_shape(cfg, layout);
    if (!s) continue;  // this hypothesis cannot describe the chirp size (odd N on lanes, 3 RX)
    auto map = chirp_word_map(layout, s->samples, s->rx);
    if (std::find(seen_maps.begin(), seen_maps.end(), map) != seen_maps.end()) continue;
    seen_maps.push_back(std::move(map));
    s->decode(analysed.data(), samples.data(), frames * s->chirps_per_frame, s->samples, s->rx);
    const auto fig = measure_spectra(samples, s->samples, max_spectra);
    // Image rejection separates the I/Q order (the wrong order is the conjugate: same spectrum
    // mirrored, so the sign flips) and penalises wrong pairings (≈0 dB); peakiness penalises
    // pairings that still happen to favour positive bins but smear the spectrum.
    detection.hypotheses.push_back({layout, fig.image_rejection_db, fig.peakiness_db,
                                    fig.image_rejection_db + fig.peakiness_db});
  }
  if (detection.hypotheses.empty()) {
    return fail(error_kind::invalid_capture,
                source_prefix(cfg) + "no lane layout can decode this config's chirp size");
  }
  std::stable_sort(detection.hypotheses.begin(), detection.hypotheses.end(),
                   [](const layout_hypothesis& a, const layout_hypothesis& b) {
                     return a.score > b.score;
                   });
  const auto& best = detection.hypotheses.front();
  detection.margin_db =
      detection.hypotheses.size() > 1 ? best.score - detection.hypotheses[1].score : 0.0;
  // Threshold, from what was measured: the correct layout leads by 21.4 dB (AWR16xx capture)
  // and 30.4 dB (IWR1443, layout B), and by 19.8–36.8 dB on synthetic tones; moving the
  // analysed frames along either capture changes the margins by less than 0.3 dB, and pure
  // noise gives margins around 0.1 dB. 6 dB is far above the noise and far below any real win.
  // The winner must also favour positive beat frequencies, or nothing looks like a radar return.
  constexpr double confident_margin_db = 6.0;
  detection.confident = detection.margin_db >= confident_margin_db && best.image_rejection_db > 3.0;
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(1);
  os << to_string(best.layout) << " fits best (image rejection " << best.image_rejection_db
     << " dB, " << detection.margin_db << " dB ahead of ";
  if (detection.hypotheses.size() > 1) {
    os << to_string(detection.hypotheses[1].layout) << ")";
  } else {
    os << "nothing else)";
  }
  os << (detection.confident ? ", a clear result"
                             : ", too close to trust: record a scene with one strong target");
  detection.verdict = os.str();
  return detection;
}

}  // namespace llmaterial::dsp
