#pragma once
/// The radar cube: frames × loops × virtual channels × samples of complex ADC values (float,
/// in ADC counts), contiguous in that order. Virtual channel v = k·R + r (conventions.md §1).
#include <complex>
#include <cstddef>
#include <span>
#include <vector>

namespace llmaterial::dsp {

using cfloat = std::complex<float>;

struct radar_cube {
  int frames = 0;
  int loops = 0;     ///< chirps of one TX slot per frame (Doppler dimension)
  int channels = 0;  ///< virtual channels Nc·R
  int samples = 0;   ///< ADC samples per chirp
  std::vector<cfloat> data;

  radar_cube() = default;
  radar_cube(int frames_, int loops_, int channels_, int samples_)
      : frames(frames_), loops(loops_), channels(channels_), samples(samples_),
        data(static_cast<std::size_t>(frames_) * loops_ * channels_ * samples_) {}

  std::size_t frame_size() const { return static_cast<std::size_t>(loops) * channels * samples; }
  std::size_t index(int f, int l, int v, int n) const {
    return ((static_cast<std::size_t>(f) * loops + l) * channels + v) * samples + n;
  }
  cfloat& at(int f, int l, int v, int n) { return data[index(f, l, v, n)]; }
  const cfloat& at(int f, int l, int v, int n) const { return data[index(f, l, v, n)]; }
  /// One frame: loops × channels × samples.
  std::span<const cfloat> frame(int f) const { return {data.data() + f * frame_size(), frame_size()}; }
  std::span<cfloat> frame(int f) { return {data.data() + f * frame_size(), frame_size()}; }
};

}  // namespace llmaterial::dsp
