#pragma once
/// Tapering windows for the range and Doppler FFTs and their gains (header-only).
#include <cmath>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

namespace llmaterial::dsp {

/// Window shapes, in the periodic ("DFT-even", Harris 1978) form w[i] = f(2πi/n): a constant across
/// the window then lands exactly in DFT bins 0 and ±1 (Hann). The symmetric form (2πi/(n−1),
/// numpy's `hanning`) leaks a static target 38–90 dB down into every Doppler bin, which at the
/// 60–80 dB SNR of tabletop objects lifts the noise floor and compresses the measured SNR by up
/// to 10 dB. numpy equivalent: np.hanning(n + 1)[:-1].
enum class window_kind { rectangular, hann, hamming, blackman_harris };

/// "rectangular", "hann", "hamming", "blackman-harris".
inline const char* to_string(window_kind k) noexcept {
  switch (k) {
    case window_kind::rectangular: return "rectangular";
    case window_kind::hann: return "hann";
    case window_kind::hamming: return "hamming";
    case window_kind::blackman_harris: return "blackman-harris";
  }
  return "hann";
}

/// Inverse of to_string (also accepts "rect", "none", "blackman_harris"); nullopt if unknown.
inline std::optional<window_kind> window_from_string(std::string_view s) noexcept {
  if (s == "rectangular" || s == "rect" || s == "none") return window_kind::rectangular;
  if (s == "hann" || s == "hanning") return window_kind::hann;
  if (s == "hamming") return window_kind::hamming;
  if (s == "blackman-harris" || s == "blackman_harris") return window_kind::blackman_harris;
  return std::nullopt;
}

/// Fills `out` with the window of length out.size() (a length-1 window is {1}). No allocation.
inline void fill_window(window_kind kind, std::span<float> out) noexcept {
  const std::size_t n = out.size();
  if (n == 0) return;
  if (n == 1 || kind == window_kind::rectangular) {
    for (auto& w : out) w = 1.0f;
    return;
  }
  constexpr double two_pi = 6.283185307179586476925;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = two_pi * static_cast<double>(i) / static_cast<double>(n);
    double w = 1.0;
    switch (kind) {
      case window_kind::hann: w = 0.5 - 0.5 * std::cos(x); break;
      case window_kind::hamming: w = 0.54 - 0.46 * std::cos(x); break;
      case window_kind::blackman_harris:  // 4-term, −92 dB sidelobes (Harris 1978)
        w = 0.35875 - 0.48829 * std::cos(x) + 0.14128 * std::cos(2 * x) - 0.01168 * std::cos(3 * x);
        break;
      case window_kind::rectangular: break;
    }
    out[i] = static_cast<float>(w);
  }
}

/// The window of length n as a new vector (allocates; for set-up code).
inline std::vector<float> make_window(window_kind kind, int n) {
  std::vector<float> w(static_cast<std::size_t>(n > 0 ? n : 0));
  fill_window(kind, w);
  return w;
}

/// Gains a window applies to a tone and to white noise: a tone of amplitude a on a bin comes out
/// as a·coherent, noise of variance σ² as σ²·noise_power; the processing SNR gain is
/// coherent²/noise_power.
struct window_gains {
  double coherent = 0;     ///< Σ w
  double noise_power = 0;  ///< Σ w²
};

/// Gains of a window given by its samples.
inline window_gains gains_of(std::span<const float> w) noexcept {
  window_gains g;
  for (float v : w) {
    g.coherent += v;
    g.noise_power += static_cast<double>(v) * v;
  }
  return g;
}

}  // namespace llmaterial::dsp
