// frame_processor::compute_ra_map (the range-angle map: FFT beamforming of an RD column, or Capon
// per range bin) and angle_near_edge.
#include "frame_processor_impl.hpp"

#include <cmath>
#include <cstddef>

namespace llmaterial::dsp {

using detail::cmul;
using detail::fc;
using detail::scaled_power;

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

bool frame_processor::angle_near_edge(double a, const target_window& w, double margin, double fov) {
  return a - w.min_angle_deg < margin || w.max_angle_deg - a < margin || std::fabs(a) > fov - margin;
}

}  // namespace llmaterial::dsp
