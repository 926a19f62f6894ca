// frame_processor::measure: the selected cell refined (re-peak, Doppler interpolation, sub-bin
// range from the channel-summed autocorrelation), its noise floor, SNR and direction of arrival.
#include "frame_processor_impl.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace llmaterial::dsp {

using detail::accumulate_power;
using detail::cmul;
using detail::dot_kernel;
using detail::dot_kernel4;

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

}  // namespace llmaterial::dsp
