// frame_processor::process / process_capture: the per-frame chain, fused channel by channel
// (decode, range window, background subtraction and Doppler window in one pass, then the range
// and Doppler FFTs and the RD map), then detect_frame().
#include "frame_processor_impl.hpp"

#include <algorithm>
#include <cstddef>
#include <string>

namespace llmaterial::dsp {

using detail::accumulate_power_grouped;
using detail::fc;
using detail::unpermute_groups;
using detail::window_chirp;
#if defined(LLM_X86)
using detail::block_shuffle;
using detail::cpu_has_avx2;
using detail::window_block_avx2;
#endif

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

}  // namespace llmaterial::dsp
